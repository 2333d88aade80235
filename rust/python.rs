//! The Python binding: converts types and errors, nothing else. Users import
//! `fractalcrush.Sample`, which wraps the `Engine` class defined here.

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray1, PyArray3, PyReadonlyArray1};
use pyo3::create_exception;
use pyo3::exceptions::{PyIndexError, PyMemoryError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::classes::ClassBuckets;
use crate::error::Error;
use crate::fracture::{self, Sampler, Weibull};
use crate::geometry;
use crate::quenched::{self, Quenched};
use crate::tree::{Tree, BOUNDARY, DISCARDED, IN_SAMPLE, SPLIT};

create_exception!(
    _core,
    NotInSampleError,
    PyValueError,
    "An operation that needs an in-sample triangle (a leaf with flag IN_SAMPLE) was given \
     another element."
);
create_exception!(
    _core,
    CapacityError,
    PyMemoryError,
    "The arrays would exceed what 32-bit element indices can address."
);

/// The one place where engine errors become Python exceptions.
fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::InvalidParameter { .. } => PyValueError::new_err(msg),
        Error::IndexOutOfRange { .. } => PyIndexError::new_err(msg),
        Error::NotInSample { .. } => NotInSampleError::new_err(msg),
        Error::CapacityExceeded { .. } | Error::OutOfMemory { .. } => CapacityError::new_err(msg),
    }
}

/// The engine behind `fractalcrush.Sample`: the tree, the Weibull parameters and the seeded
/// random number generator (ChaCha8, seeded by `seed_from_u64`).
#[pyclass(module = "fractalcrush._core")]
pub struct Engine {
    tree: Tree,
    weibull: Weibull,
    rng: ChaCha8Rng,
    sampler: Sampler,
    /// Thresholds and event queue when grain strengths are drawn once.
    quenched: Option<Quenched>,
    /// With quenched strengths: events in continuous stress (true) or batch passes (false).
    continuous: bool,
}

impl Engine {
    fn quenched_ref(&self) -> PyResult<&Quenched> {
        self.quenched.as_ref().ok_or_else(|| {
            PyValueError::new_err(
                "this sample has the paper's strengths (strength='paper'): no thresholds",
            )
        })
    }

    fn index(&self, t: i64) -> PyResult<u32> {
        if t < 0 {
            return Err(PyIndexError::new_err(format!(
                "element {t} does not exist (indices start at 0)"
            )));
        }
        self.tree.check_index(t as u64).map_err(to_py)
    }
    fn leaf(&self, t: i64) -> PyResult<u32> {
        let t = self.index(t)?;
        self.tree.check_in_sample(t).map_err(to_py)?;
        Ok(t)
    }
}

#[pymethods]
impl Engine {
    #[new]
    #[pyo3(signature = (i, j, m, a, sigma0, seed, sampler = "paper", strength = "paper", stepping = "increments"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        i: i64,
        j: i64,
        m: f64,
        a: f64,
        sigma0: f64,
        seed: u64,
        sampler: &str,
        strength: &str,
        stepping: &str,
    ) -> PyResult<Self> {
        let side = |name: &'static str, v: i64| {
            u32::try_from(v).map_err(|_| {
                to_py(Error::InvalidParameter {
                    name,
                    allowed: format!("an integer in [1, {}]", crate::tree::MAX_GRID_SIDE),
                    got: v.to_string(),
                })
            })
        };
        let tree = Tree::new(side("grid columns i", i)?, side("grid rows j", j)?).map_err(to_py)?;
        let weibull = Weibull::new(m, a, sigma0).map_err(to_py)?;
        let sampler = make_sampler(sampler, &tree)?;
        let quenched = match strength {
            "paper" => None,
            "quenched" => Some(Quenched::new(&tree, &weibull, seed)),
            other => {
                return Err(PyValueError::new_err(format!(
                    "strength must be 'paper' or 'quenched', got {other:?}"
                )))
            }
        };
        let continuous =
            match stepping {
                "increments" => false,
                "continuous" if quenched.is_some() => true,
                "continuous" => return Err(PyValueError::new_err(
                    "stepping='continuous' needs strength='quenched': with the paper's strengths \
                     every pass is a fresh trial and there is no event to step to",
                )),
                other => {
                    return Err(PyValueError::new_err(format!(
                        "stepping must be 'increments' or 'continuous', got {other:?}"
                    )))
                }
            };
        Ok(Engine {
            tree,
            weibull,
            rng: ChaCha8Rng::seed_from_u64(seed),
            sampler,
            quenched,
            continuous,
        })
    }

    #[getter]
    fn strength(&self) -> &'static str {
        if self.quenched.is_some() {
            "quenched"
        } else {
            "paper"
        }
    }

    #[getter]
    fn stepping(&self) -> &'static str {
        if self.continuous {
            "continuous"
        } else {
            "increments"
        }
    }

    /// With quenched strengths: the stress reached so far (largest σ_c split), 0 before any.
    #[getter]
    fn event_stress(&self) -> Option<f64> {
        self.quenched.as_ref().map(|q| q.stress)
    }

    /// Threshold x* of element t (quenched strengths only).
    fn threshold(&self, t: i64) -> PyResult<f64> {
        let t = self.index(t)?;
        let q = self.quenched_ref()?;
        Ok(q.threshold_of(&self.tree, t))
    }

    /// Critical stress σ_c of in-sample triangle t at its current co-ordination (quenched).
    fn critical_stress(&self, t: i64) -> PyResult<f64> {
        let t = self.leaf(t)?;
        let q = self.quenched_ref()?;
        Ok(q.critical_stress(&self.tree, &self.weibull, t))
    }

    /// Quenched strengths: σ_c of the weakest in-sample triangle (the next event).
    fn next_critical_stress(&mut self) -> PyResult<f64> {
        let (tree, weibull) = (&self.tree, &self.weibull);
        let q = self
            .quenched
            .as_mut()
            .ok_or_else(|| PyValueError::new_err("this sample has the paper's strengths"))?;
        Ok(q.next_critical_stress(tree, weibull))
    }

    #[getter]
    fn queue_bytes(&self) -> usize {
        self.quenched.as_ref().map_or(0, Quenched::heap_bytes)
    }

    #[getter]
    fn sampler(&self) -> &'static str {
        self.sampler.name()
    }

    #[getter]
    fn grid(&self) -> (u32, u32) {
        self.tree.grid()
    }
    #[getter]
    fn n(&self) -> u32 {
        self.tree.n()
    }
    #[getter]
    fn z(&self) -> u32 {
        self.tree.outside()
    }
    #[getter]
    fn n_in_sample(&self) -> u64 {
        self.tree.n_in_sample()
    }
    #[getter]
    fn n_elements(&self) -> usize {
        self.tree.len()
    }
    #[getter]
    fn master_height(&self) -> f64 {
        self.tree.master_height()
    }
    #[getter]
    fn d0(&self) -> f64 {
        self.tree.d0()
    }
    #[getter]
    fn m(&self) -> f64 {
        self.weibull.m
    }
    #[getter]
    fn a(&self) -> f64 {
        self.weibull.a
    }
    #[getter]
    fn sigma0(&self) -> f64 {
        self.weibull.sigma0
    }
    #[getter]
    fn heap_bytes(&self) -> usize {
        self.tree.heap_bytes()
    }

    fn elements_for(&self, k: u64) -> PyResult<u64> {
        self.tree.elements_for(k).map_err(to_py)
    }
    fn reserve_for(&mut self, k: u64) -> PyResult<()> {
        self.tree.reserve_for(k).map_err(to_py)
    }

    fn parents<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.tree.parents().into_pyarray(py)
    }
    fn children0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.tree.children0().into_pyarray(py)
    }
    fn children1<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.tree.children1().into_pyarray(py)
    }
    fn digits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u8>> {
        self.tree.last_digits().into_pyarray(py)
    }
    fn flags<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u8>> {
        self.tree.flags().into_pyarray(py)
    }
    fn coordination<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.tree.coordination().into_pyarray(py)
    }
    /// Size order r of every element (negative above the initial grid).
    fn size_orders<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i32>> {
        let base = (2 * self.tree.n() + 1) as i32;
        let v: Vec<i32> = self
            .tree
            .digit_counts()
            .iter()
            .map(|&d| i32::from(d) - base)
            .collect();
        v.into_pyarray(py)
    }
    fn leaves<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.tree.leaves().into_pyarray(py)
    }

    fn split(&mut self, t: i64) -> PyResult<(u32, u32)> {
        let t = self.leaf(t)?;
        self.tree.split(t).map_err(to_py)
    }
    fn neighbours(&mut self, t: i64) -> PyResult<(Vec<u32>, bool)> {
        let t = self.leaf(t)?;
        self.tree.neighbours(t).map_err(to_py)
    }
    fn search_coordination(&mut self, t: i64) -> PyResult<u32> {
        let t = self.leaf(t)?;
        Ok(self.tree.search_coordination(t))
    }
    /// Co-ordination numbers of the given in-sample triangles by the paper's search, computed
    /// afresh (not the stored values), without the GIL.
    fn search_coordination_many<'py>(
        &mut self,
        py: Python<'py>,
        indices: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, PyArray1<u32>>> {
        let idx: Vec<u32> = indices
            .as_slice()?
            .iter()
            .map(|&t| self.leaf(t))
            .collect::<PyResult<_>>()?;
        let tree = &mut self.tree;
        let out: Vec<u32> =
            py.allow_threads(|| idx.iter().map(|&t| tree.search_coordination(t)).collect());
        Ok(out.into_pyarray(py))
    }

    fn affected_triangle(&mut self, t: i64) -> PyResult<Option<u32>> {
        let t = self.leaf(t)?;
        Ok(self.tree.affected_triangle(t))
    }
    fn binary_string(&self, t: i64) -> PyResult<String> {
        let t = self.index(t)?;
        Ok(self
            .tree
            .binary_string(t)
            .iter()
            .map(|&d| char::from(b'0' + d))
            .collect())
    }
    fn depth(&self, t: i64) -> PyResult<u32> {
        Ok(self.tree.depth(self.index(t)?))
    }
    fn size_order(&self, t: i64) -> PyResult<i64> {
        Ok(self.tree.size_order(self.index(t)?))
    }
    fn size(&self, t: i64) -> PyResult<f64> {
        Ok(self.tree.size(self.index(t)?))
    }
    fn orientation(&self, t: i64) -> PyResult<u8> {
        Ok(geometry::orientation(&self.tree, self.index(t)?))
    }
    /// Vertices of the given elements, shape (k, 3, 2): right angle, clockwise 45° vertex,
    /// anticlockwise 45° vertex.
    fn vertices<'py>(
        &self,
        py: Python<'py>,
        indices: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let idx = indices.as_slice()?;
        let checked: Vec<u32> = idx
            .iter()
            .map(|&t| self.index(t))
            .collect::<PyResult<_>>()?;
        let tree = &self.tree;
        let flat: Vec<f64> = py.allow_threads(|| {
            checked
                .iter()
                .flat_map(|&t| geometry::vertices(tree, t))
                .flatten()
                .collect()
        });
        let arr = Array3::from_shape_vec((checked.len(), 3, 2), flat)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(arr.into_pyarray(py))
    }

    /// Counts of in-sample triangles per size order r (index r).
    fn counts_by_order<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.tree.counts_by_order().into_pyarray(py)
    }

    fn log_survival(&self, r: i64, c: u32, sigma: f64) -> PyResult<f64> {
        fracture::check_stress("stress", sigma).map_err(to_py)?;
        check_c(c)?;
        Ok(self.weibull.log_survival(r, c, sigma))
    }
    fn fracture_probability(&self, r: i64, c: u32, sigma: f64) -> PyResult<f64> {
        fracture::check_stress("stress", sigma).map_err(to_py)?;
        check_c(c)?;
        Ok(self.weibull.fracture_probability(r, c, sigma))
    }
    fn initial_stress(&self, survival: f64) -> PyResult<f64> {
        self.weibull.initial_stress(survival).map_err(to_py)
    }

    /// One stress increment: the paper's passes, or with quenched strengths the events up to
    /// `sigma` (continuous) or batch passes at `sigma`. Returns (passes, splits per size
    /// order, fractured, hit_max_passes, capped).
    fn increment<'py>(
        &mut self,
        py: Python<'py>,
        sigma: f64,
        tolerance: f64,
        max_passes: u32,
        max_triangles: u64,
    ) -> PyResult<IncrementTuple<'py>> {
        let (tree, sampler, rng, weibull) = (
            &mut self.tree,
            &mut self.sampler,
            &mut self.rng,
            &self.weibull,
        );
        let (quenched, continuous) = (&mut self.quenched, self.continuous);
        let out = py
            .allow_threads(|| match quenched {
                Some(q) if continuous => {
                    fracture::check_stress("stress", sigma)?;
                    let ev = q.advance(tree, weibull, sigma, max_triangles)?;
                    Ok(fracture::IncrementOutcome {
                        passes: 0,
                        splits: ev.splits,
                        fractured: ev.fractured,
                        hit_max_passes: false,
                        capped: ev.capped,
                    })
                }
                Some(q) => {
                    fracture::check_stress("stress", sigma)?;
                    quenched::batch_increment(q, tree, weibull, sigma, max_passes, max_triangles)
                }
                None => fracture::increment(
                    tree,
                    sampler,
                    rng,
                    weibull,
                    sigma,
                    tolerance,
                    max_passes,
                    max_triangles,
                ),
            })
            .map_err(to_py)?;
        Ok((
            out.passes,
            out.splits.into_pyarray(py),
            out.fractured,
            out.hit_max_passes,
            out.capped,
        ))
    }

    /// One pass at stress sigma; returns (candidates, splits per size order, fractured, capped).
    fn one_pass<'py>(
        &mut self,
        py: Python<'py>,
        sigma: f64,
        max_triangles: u64,
    ) -> PyResult<(u64, Bound<'py, PyArray1<u64>>, u64, bool)> {
        fracture::check_stress("stress", sigma).map_err(to_py)?;
        let out = self
            .sampler
            .pass(
                &mut self.tree,
                &mut self.rng,
                &self.weibull,
                sigma,
                max_triangles,
            )
            .map_err(to_py)?;
        Ok((
            out.candidates,
            out.splits.into_pyarray(py),
            out.fractured,
            out.capped,
        ))
    }

    /// Everything needed to rebuild this engine: (grid, (m, a, sigma0), (seed bytes, stream,
    /// word position), parents, children0, children1, digits, flags, coordination).
    fn get_state<'py>(&self, py: Python<'py>) -> EngineState<'py> {
        (
            self.tree.grid(),
            (self.weibull.m, self.weibull.a, self.weibull.sigma0),
            self.rng_state(py),
            self.tree.parents().into_pyarray(py),
            self.tree.children0().into_pyarray(py),
            self.tree.children1().into_pyarray(py),
            self.tree.last_digits().into_pyarray(py),
            self.tree.flags().into_pyarray(py),
            self.tree.coordination().into_pyarray(py),
        )
    }

    /// The class sampler's member lists, flattened for saving: (r, C, live, entries) per
    /// class, or None for the paper's sampler.
    #[allow(clippy::type_complexity)]
    fn sampler_state(&self) -> Option<Vec<(u32, u32, u64, Vec<u32>)>> {
        match &self.sampler {
            Sampler::Paper(_) => None,
            Sampler::Classes(b) => Some(b.export()),
        }
    }

    /// Restore the class sampler's lists saved by `sampler_state` (a mismatch with the tree
    /// raises ValueError).
    #[allow(clippy::type_complexity)]
    fn set_sampler_state(&mut self, lists: Option<Vec<(u32, u32, u64, Vec<u32>)>>) -> PyResult<()> {
        self.sampler = match lists {
            None => Sampler::Paper(Default::default()),
            Some(lists) => Sampler::Classes(
                ClassBuckets::import(&self.tree, lists)
                    .ok_or_else(|| PyValueError::new_err("class lists do not match the sample"))?,
            ),
        };
        Ok(())
    }

    /// Quenched state for saving: (seed key, stress reached, continuous), or None.
    fn quenched_state(&self) -> Option<(u64, f64, bool)> {
        self.quenched
            .as_ref()
            .map(|q| (q.seed_key(), q.stress, self.continuous))
    }

    /// Restore quenched strengths saved by `quenched_state` (the queue is rebuilt).
    fn set_quenched_state(&mut self, state: Option<(u64, f64, bool)>) {
        match state {
            None => {
                self.quenched = None;
                self.continuous = false;
            }
            Some((key, stress, continuous)) => {
                self.quenched = Some(Quenched::restore(&self.tree, &self.weibull, key, stress));
                self.continuous = continuous;
            }
        }
    }

    /// Rebuild an engine from `get_state`'s pieces; the arrays are checked (see
    /// `Tree::from_parts`) and a bad state raises ValueError.
    #[staticmethod]
    #[allow(clippy::too_many_arguments)]
    fn from_state(
        grid: (u32, u32),
        weibull: (f64, f64, f64),
        rng: (Vec<u8>, u64, u128),
        parents: PyReadonlyArray1<'_, u32>,
        children0: PyReadonlyArray1<'_, u32>,
        children1: PyReadonlyArray1<'_, u32>,
        digits: PyReadonlyArray1<'_, u8>,
        flags: PyReadonlyArray1<'_, u8>,
        coordination: PyReadonlyArray1<'_, u32>,
    ) -> PyResult<Engine> {
        let tree = Tree::from_parts(
            grid,
            parents.as_slice()?.to_vec(),
            children0.as_slice()?.to_vec(),
            children1.as_slice()?.to_vec(),
            digits.as_slice()?.to_vec(),
            flags.as_slice()?.to_vec(),
            coordination.as_slice()?.to_vec(),
        )
        .map_err(to_py)?;
        let weibull = Weibull::new(weibull.0, weibull.1, weibull.2).map_err(to_py)?;
        let seed: [u8; 32] = rng
            .0
            .as_slice()
            .try_into()
            .map_err(|_| PyValueError::new_err("the generator seed must be 32 bytes"))?;
        let mut generator = ChaCha8Rng::from_seed(seed);
        generator.set_stream(rng.1);
        generator.set_word_pos(rng.2);
        Ok(Engine {
            tree,
            weibull,
            rng: generator,
            sampler: Sampler::Paper(Default::default()),
            quenched: None,
            continuous: false,
        })
    }

    /// The generator's position, for checks that a run is resumable: (seed bytes, stream,
    /// word position).
    fn rng_state<'py>(&self, py: Python<'py>) -> (Bound<'py, PyBytes>, u64, u128) {
        (
            PyBytes::new(py, &self.rng.get_seed()),
            self.rng.get_stream(),
            self.rng.get_word_pos(),
        )
    }
}

/// (grid, weibull, rng, P, C0, C1, Z, F, coordination)
type EngineState<'py> = (
    (u32, u32),
    (f64, f64, f64),
    (Bound<'py, PyBytes>, u64, u128),
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray1<u32>>,
);

/// (passes, splits per size order, fractured, hit_max_passes, capped)
type IncrementTuple<'py> = (u32, Bound<'py, PyArray1<u64>>, u64, bool, bool);

fn make_sampler(name: &str, tree: &Tree) -> PyResult<Sampler> {
    match name {
        "paper" => Ok(Sampler::Paper(Default::default())),
        "classes" => Ok(Sampler::Classes(ClassBuckets::new(tree))),
        other => Err(PyValueError::new_err(format!(
            "sampler must be 'paper' or 'classes', got {other:?}"
        ))),
    }
}

fn check_c(c: u32) -> PyResult<()> {
    if c < 3 {
        return Err(PyValueError::new_err(format!(
            "co-ordination must be an integer >= 3, got {c}"
        )));
    }
    Ok(())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Engine>()?;
    m.add("SPLIT", SPLIT)?;
    m.add("IN_SAMPLE", IN_SAMPLE)?;
    m.add("BOUNDARY", BOUNDARY)?;
    m.add("DISCARDED", DISCARDED)?;
    m.add("MAX_GRID_SIDE", crate::tree::MAX_GRID_SIDE)?;
    m.add("NotInSampleError", m.py().get_type::<NotInSampleError>())?;
    m.add("CapacityError", m.py().get_type::<CapacityError>())?;
    Ok(())
}
