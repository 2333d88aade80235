//! The Python binding: converts types and errors, nothing else. Users import
//! `fractalcrush.Sample`, which wraps the `Engine` class defined here around
//! [`crate::engine::Engine`].
//!
//! Threads. The engine sits behind a mutex taken by each call, and a thread can *hold* the
//! sample for a sequence of calls (`hold`/`release`: a compression, a save, a pickle). While
//! one thread holds it every other thread's call is refused with `SampleBusyError` at once,
//! and the holder's own calls never are: a call of another thread that was already running
//! when the hold was taken is waited for, without the GIL. Outside a hold, two threads' calls
//! take turns (each waits, without the GIL, for the one in progress).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard, TryLockError};

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadwriteArray2};
use pyo3::create_exception;
use pyo3::exceptions::{
    PyIndexError, PyMemoryError, PyOverflowError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyString};

use crate::engine::{Engine as Core, Stop};
use crate::error::Error;
use crate::geometry;
use crate::raster::{
    edge_coverage, paint_elements, paint_prefix, rasterise, Image, Quantity, Window,
};
use crate::record::StopReason;
use crate::state::{config_from, ArrayBuf, ArrayIn, Dtype, Scalar, ARRAYS, STATE_VERSION};
use crate::tree::{BOUNDARY, DISCARDED, IN_SAMPLE, MAX_GRID_SIDE, SPLIT};

create_exception!(
    _core,
    NotInSampleError,
    PyValueError,
    "Needs an in-sample triangle."
);
create_exception!(
    _core,
    CapacityError,
    PyMemoryError,
    "The sample exceeds the memory."
);
create_exception!(
    _core,
    SampleFileError,
    PyValueError,
    "A damaged or inconsistent state."
);
create_exception!(
    _core,
    SampleBusyError,
    PyRuntimeError,
    "Another thread uses the sample."
);

/// The one place where engine errors become Python exceptions.
fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::InvalidParameter { .. } | Error::NoProgress { .. } => PyValueError::new_err(msg),
        Error::IndexOutOfRange { .. } => PyIndexError::new_err(msg),
        Error::NotInSample { .. } => NotInSampleError::new_err(msg),
        Error::CapacityExceeded { .. } | Error::OutOfMemory { .. } => CapacityError::new_err(msg),
        Error::StressOverflow { .. } => PyOverflowError::new_err(msg),
        Error::InvalidState { .. } => SampleFileError::new_err(msg),
        Error::WrongState { .. } | Error::Damaged => PyRuntimeError::new_err(msg),
    }
}

type R<T> = PyResult<T>;

/// (a record started, its rows, what stopped the last compression, triangles in the sample).
type RecordKey = (bool, usize, String, u64);
/// [`Engine::record_columns`]'s answer.
type RecordColumns<'py> = (
    RecordKey,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray2<u64>>,
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray1<u64>>,
);

#[pyclass(module = "fractalcrush._core", frozen)]
pub struct Engine {
    core: Mutex<Core>,
    /// (the thread holding the sample, how many holds it has taken): 0 holds is free. Taken
    /// only for a moment, never across a call of the engine.
    holder: Mutex<(u64, u32)>,
}

/// Numbers for threads, 1, 2, ... in the order they first call an engine (0 is no thread).
static THREADS: AtomicU64 = AtomicU64::new(1);
thread_local! {
    static THREAD: u64 = THREADS.fetch_add(1, Ordering::Relaxed);
}

fn busy() -> PyErr {
    SampleBusyError::new_err(
        "sample is busy: another thread is compressing, saving or pickling it; wait for it, \
         or give each thread its own Sample",
    )
}

impl Engine {
    fn wrap(core: Core) -> Engine {
        Engine {
            core: Mutex::new(core),
            holder: Mutex::new((0, 0)),
        }
    }

    fn holder(&self) -> MutexGuard<'_, (u64, u32)> {
        // (a plain pair: a panic elsewhere cannot leave it half-written)
        self.holder.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Refused if another thread holds the sample.
    fn refuse_if_held_elsewhere(&self) -> R<()> {
        let me = THREAD.with(|t| *t);
        match *self.holder() {
            (thread, holds) if holds > 0 && thread != me => Err(busy()),
            _ => Ok(()),
        }
    }

    /// The engine for one call: refused if another thread holds the sample, else taken as
    /// soon as a call in progress in another thread ends (waited for without the GIL, which
    /// that call may need to finish).
    fn lock(&self, py: Python<'_>) -> R<MutexGuard<'_, Core>> {
        loop {
            self.refuse_if_held_elsewhere()?;
            match self.core.try_lock() {
                Ok(guard) => {
                    // (a hold taken by another thread while this one waited)
                    self.refuse_if_held_elsewhere()?;
                    return Ok(guard);
                }
                Err(TryLockError::WouldBlock) => py.allow_threads(|| drop(self.core.lock())),
                Err(TryLockError::Poisoned(_)) => {
                    return Err(PyRuntimeError::new_err("the sample failed part-way"))
                }
            }
        }
    }
}

impl Engine {
    /// A picture drawn by `draw` of the region `extent` (default the whole sample), without
    /// the GIL: (height × width array, in-sample triangles met).
    fn image<'py, T: numpy::Element + Send>(
        &self,
        py: Python<'py>,
        extent: Option<(f64, f64, f64, f64)>,
        draw: impl FnOnce(&crate::tree::Tree, Window) -> crate::error::Result<Image<T>> + Send,
    ) -> R<(Bound<'py, PyArray2<T>>, u64)> {
        let c = self.lock(py)?;
        let tree = c.tree();
        let window = plane_window(tree, extent)?;
        let r = py.allow_threads(|| draw(tree, window)).map_err(to_py)?;
        let arr = Array2::from_shape_vec((r.height, r.width), r.values)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok((arr.into_pyarray(py), r.leaves))
    }
}

/// The window of a picture: `extent`, or the whole grid. The engine's pictures draw the plane
/// grid; a block of tetrahedra is drawn by its planar sections (`fractalcrush.sections`), so
/// they refuse it rather than draw nonsense.
fn plane_window(tree: &crate::tree::Tree, extent: Option<(f64, f64, f64, f64)>) -> R<Window> {
    if tree.dimension() == 3 {
        let why = "the engine's pictures draw the plane grid; a block of tetrahedra is drawn by \
                   its planar sections (fractalcrush.sections)";
        return Err(to_py(Error::WrongState { why: why.into() }));
    }
    Ok(extent.map_or_else(
        || Window::sample(tree),
        |(x0, x1, y0, y1)| Window { x0, x1, y0, y1 },
    ))
}

/// An element index from Python (negative ones do not exist).
fn idx(core: &Core, t: i64) -> R<u32> {
    let len = core.tree().len() as u64;
    let out = Error::IndexOutOfRange {
        index: t.max(0) as u64,
        len,
    };
    u64::try_from(t)
        .ok()
        .filter(|&u| u < len)
        .map(|u| u as u32)
        .ok_or_else(|| to_py(out))
}

fn array(py: Python<'_>, b: ArrayBuf) -> PyObject {
    match b {
        ArrayBuf::U8(v) => v.into_pyarray(py).into_any().unbind(),
        ArrayBuf::U32(v) => v.into_pyarray(py).into_any().unbind(),
        ArrayBuf::U64(v) => v.into_pyarray(py).into_any().unbind(),
        ArrayBuf::F64(v) => v.into_pyarray(py).into_any().unbind(),
    }
}

fn scalars_from(d: &Bound<'_, PyDict>) -> R<BTreeMap<String, Scalar>> {
    let mut out = BTreeMap::new();
    for (k, v) in d.iter() {
        let k: String = k.extract()?;
        let s = if v.is_none() {
            Scalar::Null
        } else if v.is_instance_of::<PyBool>() {
            Scalar::Bool(v.extract()?)
        } else if v.is_instance_of::<PyInt>() {
            let big = |_| PyValueError::new_err(format!("{k}: integer beyond 128 bits"));
            Scalar::Int(v.extract().map_err(big)?)
        } else if v.is_instance_of::<PyFloat>() {
            Scalar::Float(v.extract()?)
        } else if v.is_instance_of::<PyString>() {
            Scalar::Str(v.extract()?)
        } else {
            return Err(PyValueError::new_err(format!(
                "{k}: not a number, string, bool or None"
            )));
        };
        out.insert(k, s);
    }
    Ok(out)
}

/// Remove `key` from `params` and convert it (absent: the default).
fn take<'py, T: FromPyObject<'py> + Default>(params: &Bound<'py, PyDict>, key: &str) -> R<T> {
    match params.get_item(key)? {
        Some(v) => {
            params.del_item(key)?;
            v.extract()
        }
        None => Ok(T::default()),
    }
}

/// Read-only views of the arrays handed to `from_state`, held while the engine reads them.
enum Held<'py> {
    U8(PyReadonlyArray1<'py, u8>),
    U32(PyReadonlyArray1<'py, u32>),
    U64(PyReadonlyArray1<'py, u64>),
    F64(PyReadonlyArray1<'py, f64>),
}

#[pymethods]
impl Engine {
    /// A new sample from its parameters, by the names of `state_scalars` (grid_i, grid_j, m,
    /// a, sigma0, seed, initial_survival, factor, tolerance, max_passes, snapshot_every,
    /// sampler, strength, stepping, boundary), `voids`, a list of positions, `materials`, a
    /// list of (m, a, sigma0) sets, and `material_map`, bytes: the set of each initial
    /// triangle (both absent for the scalars).
    #[new]
    fn new(py: Python<'_>, params: &Bound<'_, PyDict>) -> R<Self> {
        let params = params.copy()?;
        let voids: Vec<i64> = take(&params, "voids")?;
        let materials: Vec<(f64, f64, f64)> = take(&params, "materials")?;
        let map = match params.get_item("material_map")? {
            Some(v) => {
                params.del_item("material_map")?;
                v.downcast::<PyBytes>()?.as_bytes().to_vec()
            }
            None => Vec::new(),
        };
        let mut config = config_from(&scalars_from(&params)?).map_err(to_py)?;
        config.voids = voids;
        config.materials = materials.into_iter().map(|(m, a, s)| [m, a, s]).collect();
        config.material_map = map;
        let core = py.allow_threads(|| Core::new(&config)).map_err(to_py)?;
        Ok(Engine::wrap(core))
    }

    /// Hold the sample for this thread until `release` (holds nest): every other thread's
    /// call is refused meanwhile. Refused if another thread holds it.
    fn hold(&self) -> R<()> {
        let me = THREAD.with(|t| *t);
        let mut h = self.holder();
        if h.1 > 0 && h.0 != me {
            return Err(busy());
        }
        *h = (me, h.1 + 1);
        Ok(())
    }
    /// Give back one hold of `hold`.
    fn release(&self) -> R<()> {
        let me = THREAD.with(|t| *t);
        let mut h = self.holder();
        if h.1 == 0 || h.0 != me {
            return Err(PyRuntimeError::new_err(
                "release of a sample this thread does not hold",
            ));
        }
        h.1 -= 1;
        Ok(())
    }

    /// The record in one call, so that it is one state: ((started, rows, stopped_by,
    /// triangles in the sample), stress, n_triangles, passes, splits (rows × width),
    /// hit_max_passes, initial counts per size order), or None if its first part equals
    /// `unless` (nothing changed since the caller's copy). Before any compression: no rows,
    /// and the sample's counts per size order.
    #[pyo3(signature = (unless=None))]
    fn record_columns<'py>(
        &self,
        py: Python<'py>,
        unless: Option<RecordKey>,
    ) -> R<Option<RecordColumns<'py>>> {
        let c = self.lock(py)?;
        let r = c.record();
        let key = (
            r.is_some(),
            r.map_or(0, |r| r.len()),
            r.and_then(|r| r.stopped_by)
                .map_or("", StopReason::name)
                .to_string(),
            c.tree().n_in_sample(),
        );
        if unless.as_ref() == Some(&key) {
            return Ok(None);
        }
        let Some(r) = r else {
            return Ok(Some((
                key,
                Vec::<f64>::new().into_pyarray(py),
                Vec::<u64>::new().into_pyarray(py),
                Vec::<u64>::new().into_pyarray(py),
                Array2::<u64>::zeros((0, 0)).into_pyarray(py),
                Vec::<u8>::new().into_pyarray(py),
                c.tree().counts_by_order().into_pyarray(py),
            )));
        };
        let (rows, width) = (r.len(), r.width());
        let table = r.splits_range(width, 0, rows * width).map_err(to_py)?;
        let splits = Array2::from_shape_vec((rows, width), table)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Some((
            key,
            r.stress.clone().into_pyarray(py),
            r.n_triangles.clone().into_pyarray(py),
            r.passes.clone().into_pyarray(py),
            splits.into_pyarray(py),
            r.hit_max_passes.clone().into_pyarray(py),
            r.initial_counts.clone().into_pyarray(py),
        )))
    }

    /// Scalars of the state (parameters, generator, record), as a dict.
    fn state_scalars<'py>(&self, py: Python<'py>) -> R<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in self.lock(py)?.state_scalars() {
            match v {
                Scalar::Int(v) => d.set_item(k, v)?,
                Scalar::Float(v) => d.set_item(k, v)?,
                Scalar::Str(v) => d.set_item(k, v)?,
                Scalar::Bool(v) => d.set_item(k, v)?,
                Scalar::Null => d.set_item(k, py.None())?,
            }
        }
        Ok(d)
    }
    fn state_len(&self, py: Python<'_>, name: &str) -> R<usize> {
        self.lock(py)?.state_len(name).map_err(to_py)
    }
    fn state_chunk(&self, py: Python<'_>, name: &str, start: usize, stop: usize) -> R<PyObject> {
        Ok(array(
            py,
            self.lock(py)?
                .state_chunk(name, start, stop)
                .map_err(to_py)?,
        ))
    }
    #[staticmethod]
    fn from_state(
        py: Python<'_>,
        scalars: &Bound<'_, PyDict>,
        arrays: &Bound<'_, PyDict>,
    ) -> R<Engine> {
        let file_error = |e: PyErr| SampleFileError::new_err(e.to_string());
        let scalars = scalars_from(scalars).map_err(file_error)?;
        let mut held = Vec::new();
        for &(name, dtype) in ARRAYS {
            let Some(a) = arrays.get_item(name)? else {
                continue;
            };
            let wrong =
                |_| SampleFileError::new_err(format!("{name}: not a 1-d {} array", dtype.numpy()));
            held.push((
                name,
                match dtype {
                    Dtype::U8 => Held::U8(a.extract().map_err(wrong)?),
                    Dtype::U32 => Held::U32(a.extract().map_err(wrong)?),
                    Dtype::U64 => Held::U64(a.extract().map_err(wrong)?),
                    Dtype::F64 => Held::F64(a.extract().map_err(wrong)?),
                },
            ));
        }
        let mut views = BTreeMap::new();
        for (name, h) in &held {
            let view = match h {
                Held::U8(a) => a.as_slice().map(ArrayIn::U8),
                Held::U32(a) => a.as_slice().map(ArrayIn::U32),
                Held::U64(a) => a.as_slice().map(ArrayIn::U64),
                Held::F64(a) => a.as_slice().map(ArrayIn::F64),
            };
            views.insert(
                *name,
                view.map_err(|_| SampleFileError::new_err(format!("{name}: not contiguous")))?,
            );
        }
        // Restoring rebuilds the tree and recomputes everything derived: without the GIL.
        let core = py
            .allow_threads(|| Core::from_state(&scalars, &views))
            .map_err(to_py)?;
        Ok(Engine::wrap(core))
    }

    /// (n, z, master height h, d0) of the grid.
    fn grid_geometry(&self, py: Python<'_>) -> R<(u32, u32, f64, f64)> {
        let c = self.lock(py)?;
        Ok((
            c.tree().n(),
            c.tree().outside(),
            c.tree().master_height(),
            c.tree().d0(),
        ))
    }
    /// (triangles in the sample, elements, bytes held by arrays and sampler, by the sampler).
    fn sizes(&self, py: Python<'_>) -> R<(u64, usize, usize, usize)> {
        let c = self.lock(py)?;
        Ok((
            c.tree().n_in_sample(),
            c.tree().len(),
            c.heap_bytes(),
            c.sampler_bytes(),
        ))
    }
    /// (stress of the next increment, the events' stress or None, increments recorded).
    fn progress(&self, py: Python<'_>) -> R<(f64, Option<f64>, usize)> {
        let c = self.lock(py)?;
        Ok((
            c.next_stress().map_err(to_py)?,
            c.event_stress(),
            c.record().map_or(0, |r| r.len()),
        ))
    }
    /// A per-element array (parents, children0, children1, digits, flags, coordination,
    /// size_orders), or leaves, initial_triangles, or counts_by_order.
    fn array(&self, py: Python<'_>, name: &str) -> R<PyObject> {
        let c = self.lock(py)?;
        let t = c.tree();
        let b = match name {
            "parents" => t.parents().map(ArrayBuf::U32),
            "children0" => t.children0().map(ArrayBuf::U32),
            "children1" => t.children1().map(ArrayBuf::U32),
            "digits" => t.last_digits().map(ArrayBuf::U8),
            "flags" => t.flags().map(ArrayBuf::U8),
            "coordination" => c.sample().coordination().map(ArrayBuf::U32),
            "materials" => t.materials().map(ArrayBuf::U8),
            "initial_positions" => t.initial_positions().map(ArrayBuf::U32),
            "leaves" => t.leaves().map(ArrayBuf::U32),
            "void_elements" => Ok(ArrayBuf::U32(t.voids().iter().map(|v| v.1).collect())),
            "initial_triangles" => t.initial_triangles().map(ArrayBuf::U32),
            "counts_by_order" => Ok(ArrayBuf::U64(t.counts_by_order())),
            "size_orders" => {
                return Ok(t
                    .size_orders()
                    .map_err(to_py)?
                    .into_pyarray(py)
                    .into_any()
                    .unbind())
            }
            other => return Err(PyValueError::new_err(format!("no array {other:?}"))),
        };
        Ok(array(py, b.map_err(to_py)?))
    }

    fn split(&self, py: Python<'_>, t: i64) -> R<(u32, u32)> {
        let mut c = self.lock(py)?;
        let t = idx(&c, t)?;
        c.split(t).map(|s| s.children).map_err(to_py)
    }
    fn neighbours(&self, py: Python<'_>, t: i64) -> R<(Vec<u32>, bool)> {
        let mut c = self.lock(py)?;
        let t = idx(&c, t)?;
        c.neighbours(t).map_err(to_py)
    }
    fn affected_triangle(&self, py: Python<'_>, t: i64) -> R<Option<u32>> {
        let mut c = self.lock(py)?;
        let t = idx(&c, t)?;
        c.affected_triangle(t).map_err(to_py)
    }
    fn affected_elements(&self, py: Python<'_>, t: i64) -> R<Vec<u32>> {
        let mut c = self.lock(py)?;
        let t = idx(&c, t)?;
        c.affected_elements(t).map_err(to_py)
    }
    /// Co-ordination numbers of in-sample triangles by the search (not the stored values).
    fn search_coordination<'py>(
        &self,
        py: Python<'py>,
        indices: PyReadonlyArray1<'py, i64>,
    ) -> R<Bound<'py, PyArray1<u32>>> {
        let mut c = self.lock(py)?;
        let idx: Vec<u32> = indices
            .as_slice()?
            .iter()
            .map(|&t| idx(&c, t))
            .collect::<R<_>>()?;
        let core = &mut *c;
        let out = py.allow_threads(|| {
            idx.iter()
                .map(|&t| core.search_coordination(t))
                .collect::<Result<Vec<u32>, _>>()
        });
        Ok(out.map_err(to_py)?.into_pyarray(py))
    }
    /// (binary string, size order r, size d, orientation) of element t.
    fn element(&self, py: Python<'_>, t: i64) -> R<(String, i64, f64, u8)> {
        let c = self.lock(py)?;
        let (t, tree) = (idx(&c, t)?, c.tree());
        let s = tree
            .binary_string(t)
            .iter()
            .map(|&d| char::from(b'0' + d))
            .collect();
        Ok((
            s,
            tree.size_order(t),
            tree.size(t),
            // (in 3-D the tetrahedron's tag k of the bisection rule, 1..=3)
            if tree.dimension() == 3 {
                crate::kuhn::tag(tree.depth(t)) as u8
            } else {
                geometry::orientation(tree, t)
            },
        ))
    }
    /// Vertices of elements, shape (k, 3, 2): right angle, clockwise and anticlockwise 45°.
    fn vertices<'py>(
        &self,
        py: Python<'py>,
        indices: PyReadonlyArray1<'py, i64>,
    ) -> R<Bound<'py, PyArray3<f64>>> {
        let c = self.lock(py)?;
        let checked: Vec<u32> = indices
            .as_slice()?
            .iter()
            .map(|&t| idx(&c, t))
            .collect::<R<_>>()?;
        let tree = c.tree();
        if tree.dimension() == 3 {
            // Kuhn tetrahedra: (k, 4, 3), [x0, x1, x2, x3] in cube sides
            let flat: Vec<f64> = py.allow_threads(|| {
                checked
                    .iter()
                    .flat_map(|&t| crate::kuhn::vertices(tree, t))
                    .flatten()
                    .collect()
            });
            let arr = Array3::from_shape_vec((checked.len(), 4, 3), flat)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            return Ok(arr.into_pyarray(py));
        }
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
    /// Figure 12 as a picture, without the GIL: (height × width int32 array of the size order
    /// or co-ordination under each pixel, row 0 at y0, −1 outside the sample; in-sample
    /// triangles met). `extent` = (x0, x1, y0, y1), default the whole sample.
    fn raster<'py>(
        &self,
        py: Python<'py>,
        quantity: &str,
        width: usize,
        height: usize,
        extent: Option<(f64, f64, f64, f64)>,
    ) -> R<(Bound<'py, PyArray2<i32>>, u64)> {
        let quantity = match quantity {
            "size" => Quantity::SizeOrder,
            "coordination" => Quantity::Coordination,
            other => {
                let e = Error::parameter("color_by", "'size' or 'coordination'", other);
                return Err(to_py(e));
            }
        };
        self.image(py, extent, |tree, window| {
            rasterise(tree, window, width, height, quantity)
        })
    }
    /// The ink of the triangles' edges, without the GIL: (height × width float32 array of
    /// the area of each pixel covered by strokes `line_width` pixels wide along every
    /// in-sample triangle's edges, row 0 at y0; in-sample triangles met).
    fn edge_coverage<'py>(
        &self,
        py: Python<'py>,
        width: usize,
        height: usize,
        extent: Option<(f64, f64, f64, f64)>,
        line_width: f64,
    ) -> R<(Bound<'py, PyArray2<f32>>, u64)> {
        self.image(py, extent, |tree, window| {
            edge_coverage(tree, window, width, height, line_width)
        })
    }
    /// Figure 12 painted a few triangles at a time (a movie's frames, each over the last), in
    /// place on `keys` (height × width uint64, the working keys of `raster`), without the GIL:
    /// the leaves of the element prefix `..end` among `first..end`, or, given `elements`, those
    /// in-sample leaves. Returns the triangles painted.
    fn paint(
        &self,
        py: Python<'_>,
        mut keys: PyReadwriteArray2<'_, u64>,
        extent: Option<(f64, f64, f64, f64)>,
        first: usize,
        end: usize,
        elements: Option<PyReadonlyArray1<'_, i64>>,
    ) -> R<u64> {
        let c = self.lock(py)?;
        let tree = c.tree();
        let window = plane_window(tree, extent)?;
        let (height, width) = keys.as_array().dim();
        let keys = keys.as_slice_mut()?;
        let out = match elements {
            None => {
                py.allow_threads(|| paint_prefix(tree, window, (width, height), keys, first, end))
            }
            Some(list) => {
                let checked: Vec<u32> = list
                    .as_slice()?
                    .iter()
                    .map(|&t| idx(&c, t))
                    .collect::<R<_>>()?;
                py.allow_threads(|| paint_elements(tree, window, (width, height), keys, &checked))
            }
        };
        out.map_err(to_py)
    }
    /// (threshold x*, critical stress σ_c or None for a triangle not in the sample): quenched.
    fn strength_of(&self, py: Python<'_>, t: i64) -> R<(f64, Option<f64>)> {
        let c = self.lock(py)?;
        let t = idx(&c, t)?;
        let sigma = (c.tree().flag(t) == IN_SAMPLE)
            .then(|| c.critical_stress(t))
            .transpose();
        Ok((c.threshold(t).map_err(to_py)?, sigma.map_err(to_py)?))
    }
    fn next_critical_stress(&self, py: Python<'_>) -> R<f64> {
        self.lock(py)?.next_critical_stress().map_err(to_py)
    }
    /// (ln Ps, 1 − Ps) of eq. (1) for size order r, co-ordination c and stress σ, in
    /// material k.
    fn survival(&self, py: Python<'_>, r: i64, c: i64, sigma: f64, k: usize) -> R<(f64, f64)> {
        crate::weibull::check_stress("stress", sigma).map_err(to_py)?;
        let bad = || to_py(Error::parameter("c", "an integer in [3, 2^32 - 1]", c));
        let c = u32::try_from(c).ok().filter(|&c| c >= 3).ok_or_else(bad)?;
        let engine = self.lock(py)?;
        let list = engine.materials().list();
        let allowed = format!("a material index in [0, {})", list.len());
        let w = *list
            .get(k)
            .ok_or_else(|| to_py(Error::parameter("material", allowed, k)))?;
        Ok((
            w.log_survival(r, c, sigma),
            w.fracture_probability(r, c, sigma),
        ))
    }
    fn initial_stress(&self, py: Python<'_>) -> R<f64> {
        self.lock(py)?.initial_stress().map_err(to_py)
    }
    fn elements_for(&self, py: Python<'_>, k: i64) -> R<u64> {
        self.lock(py)?.elements_for(k).map_err(to_py)
    }
    fn reserve_for(&self, py: Python<'_>, k: i64) -> R<()> {
        let mut c = self.lock(py)?;
        let core = &mut *c;
        py.allow_threads(|| core.reserve_for(k)).map_err(to_py)
    }
    /// One pass at stress sigma: (candidates, splits per size order, fractured, capped).
    fn fracture_pass<'py>(
        &self,
        py: Python<'py>,
        sigma: f64,
        max_triangles: i64,
    ) -> R<(u64, Bound<'py, PyArray1<u64>>, u64, bool)> {
        let mut c = self.lock(py)?;
        let core = &mut *c;
        let out = py
            .allow_threads(|| core.pass(sigma, max_triangles))
            .map_err(to_py)?;
        Ok((
            out.candidates,
            out.splits.into_pyarray(py),
            out.fractured,
            out.capped,
        ))
    }
    /// Up to `budget` recorded increments under the stopping rules, without the GIL: (the
    /// increments made, the name of the rule that stopped the call or None).
    fn compress(
        &self,
        py: Python<'_>,
        until_triangles: Option<i64>,
        until_stress: Option<f64>,
        increments: Option<i64>,
        max_triangles: Option<i64>,
        budget: u64,
    ) -> R<(u64, Option<&'static str>)> {
        let stop =
            Stop::new(until_triangles, until_stress, increments, max_triangles).map_err(to_py)?;
        let mut c = self.lock(py)?;
        let core = &mut *c;
        let out = py
            .allow_threads(|| core.compress_until(&stop, budget))
            .map_err(to_py)?;
        Ok((out.increments, out.stopped_by.map(StopReason::name)))
    }
    fn set_stopped_by(&self, py: Python<'_>, name: &str) -> R<()> {
        let reason = StopReason::parse(name).map_err(to_py)?;
        self.lock(py)?.set_stopped_by(reason);
        Ok(())
    }
    /// A new engine as this one was after increment k, without the GIL.
    fn at_increment(&self, py: Python<'_>, k: i64) -> R<Engine> {
        let c = self.lock(py)?;
        let core = &*c;
        let out = py.allow_threads(|| core.at_increment(k)).map_err(to_py)?;
        Ok(Engine::wrap(out))
    }
    /// Where each increment's splits end in the split sequence (entry 0: where the record
    /// starts).
    fn increment_ends<'py>(&self, py: Python<'py>) -> R<Bound<'py, PyArray1<u64>>> {
        Ok(self.lock(py)?.increment_ends().into_pyarray(py))
    }
    /// A cursor over this engine's increments and the engine it advances (at increment 0).
    fn replay(&self, py: Python<'_>) -> R<(Replay, Engine)> {
        let c = self.lock(py)?;
        let core = &*c;
        let (cursor, engine) = py
            .allow_threads(|| crate::replay::Replay::start(core, None))
            .map_err(to_py)?;
        Ok((
            Replay {
                inner: Mutex::new(cursor),
            },
            Engine::wrap(engine),
        ))
    }
}

/// [`crate::replay::Replay`]: advances the engine `Engine.replay` made with it.
#[pyclass(module = "fractalcrush._core", frozen)]
pub struct Replay {
    inner: Mutex<crate::replay::Replay>,
}

#[pymethods]
impl Replay {
    /// Bring `engine` to increment k (ascending), without the GIL.
    fn advance(&self, py: Python<'_>, engine: &Engine, k: i64) -> R<()> {
        let mut cursor = self.inner.lock().map_err(|_| busy())?;
        let mut c = engine.lock(py)?;
        let (cursor, core) = (&mut *cursor, &mut *c);
        py.allow_threads(|| cursor.advance(core, k)).map_err(to_py)
    }
    /// Increments replayed so far.
    #[getter]
    fn at(&self) -> R<usize> {
        Ok(self.inner.lock().map_err(|_| busy())?.at())
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<Engine>()?;
    m.add_class::<Replay>()?;
    for (name, flag) in [
        ("SPLIT", SPLIT),
        ("IN_SAMPLE", IN_SAMPLE),
        ("BOUNDARY", BOUNDARY),
        ("DISCARDED", DISCARDED),
    ] {
        m.add(name, flag)?;
    }
    m.add("MAX_GRID_SIDE", MAX_GRID_SIDE)?;
    m.add("MAX_TRIANGLES", crate::engine::MAX_TRIANGLES)?;
    m.add("STATE_VERSION", STATE_VERSION)?;
    m.add(
        "STATE_ARRAYS",
        ARRAYS
            .iter()
            .map(|&(n, d)| (n, d.numpy()))
            .collect::<Vec<_>>(),
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("NotInSampleError", py.get_type::<NotInSampleError>())?;
    m.add("CapacityError", py.get_type::<CapacityError>())?;
    m.add("SampleFileError", py.get_type::<SampleFileError>())?;
    m.add("SampleBusyError", py.get_type::<SampleBusyError>())?;
    Ok(())
}
