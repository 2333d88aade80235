//! The Python binding: converts types and errors, nothing else. Users import
//! `fractalcrush.Sample`, which wraps the `Engine` class defined here around
//! [`crate::engine::Engine`].
//!
//! Threads. A sample is used by one thread at a time through pyo3's own borrow checking: a
//! call that changes it borrows it mutably, one that reads it shares it, and a call that
//! finds it borrowed otherwise is refused with `SampleBusyError` (mapped in [`busy`]). Every
//! call holds the GIL from start to end, so that two threads' calls take turns and never meet
//! one another, but two: the increments of a compression run without the GIL while the
//! sample is borrowed mutably, and between two of them, while the callbacks run, it is
//! shared (read and saved by anyone, changed by no one); a save or a pickle (`reading`)
//! shares it while Python writes it out.

use std::collections::BTreeMap;

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadwriteArray2};
use pyo3::create_exception;
use pyo3::exceptions::{
    PyIndexError, PyKeyboardInterrupt, PyMemoryError, PyOverflowError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::pycell::{PyBorrowError, PyBorrowMutError};
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyString};

use crate::compression::Stop;
use crate::engine::Engine as Core;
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

#[pyclass(module = "fractalcrush._core")]
pub struct Engine {
    core: Core,
}

/// The engine's verbs, called on the sample a borrow holds.
impl std::ops::Deref for Engine {
    type Target = Core;
    fn deref(&self) -> &Core {
        &self.core
    }
}
impl std::ops::DerefMut for Engine {
    fn deref_mut(&mut self) -> &mut Core {
        &mut self.core
    }
}

/// The one place where a refused borrow becomes a Python exception.
fn busy<E>(_: E) -> PyErr {
    SampleBusyError::new_err(
        "sample is busy: another thread is compressing, saving or pickling it, or this is called \
         from its own callback, which may read and save the sample but not change it; wait \
         for that call to end, or give each thread its own Sample",
    )
}

/// The sample, shared with other readers: refused while a call changes it.
fn read<'py>(slf: &Bound<'py, Engine>) -> R<PyRef<'py, Engine>> {
    slf.try_borrow().map_err(busy::<PyBorrowError>)
}

/// The sample, for a call that changes it: refused while another call uses it.
fn write<'py>(slf: &Bound<'py, Engine>) -> R<PyRefMut<'py, Engine>> {
    slf.try_borrow_mut().map_err(busy::<PyBorrowMutError>)
}

/// The sample for a compression's next increment. Its callbacks are over, and no call of this
/// thread is using it; a call of another thread that shares it (a save that began during a
/// callback, which runs Python code and so lets the GIL go) is waited for, without the GIL.
fn write_after_callbacks<'py>(
    slf: &Bound<'py, Engine>,
    py: Python<'py>,
) -> R<PyRefMut<'py, Engine>> {
    loop {
        if let Ok(c) = slf.try_borrow_mut() {
            return Ok(c);
        }
        py.allow_threads(|| std::thread::sleep(std::time::Duration::from_micros(200)));
    }
}

impl Engine {
    fn wrap(core: Core) -> Engine {
        Engine { core }
    }
}

impl Engine {
    /// A picture drawn by `draw` of the region `extent` (default the whole sample): (height × width array, in-sample triangles met).
    fn image<'py, T: numpy::Element + Send>(
        slf: &Bound<'py, Engine>,
        py: Python<'py>,
        extent: Option<(f64, f64, f64, f64)>,
        draw: impl FnOnce(&crate::tree::Tree, Window) -> crate::error::Result<Image<T>> + Send,
    ) -> R<(Bound<'py, PyArray2<T>>, u64)> {
        let c = read(slf)?;
        let tree = c.tree();
        let window = plane_window(tree, extent)?;
        let r = draw(tree, window).map_err(to_py)?;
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

    /// The record in one call, so that it is one state: ((started, rows, stopped_by,
    /// triangles in the sample), stress, n_triangles, passes, splits (rows × width),
    /// hit_max_passes, initial counts per size order), or None if its first part equals
    /// `unless` (nothing changed since the caller's copy). Before any compression: no rows,
    /// and the sample's counts per size order.
    #[pyo3(signature = (unless=None))]
    fn record_columns<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        unless: Option<RecordKey>,
    ) -> R<Option<RecordColumns<'py>>> {
        let c = read(slf)?;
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
    fn state_scalars<'py>(slf: &Bound<'py, Self>, py: Python<'py>) -> R<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in read(slf)?.state_scalars() {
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
    fn state_len(slf: &Bound<'_, Self>, name: &str) -> R<usize> {
        read(slf)?.state_len(name).map_err(to_py)
    }
    fn state_chunk(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        name: &str,
        start: usize,
        stop: usize,
    ) -> R<PyObject> {
        Ok(array(
            py,
            read(slf)?.state_chunk(name, start, stop).map_err(to_py)?,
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
    fn grid_geometry(slf: &Bound<'_, Self>) -> R<(u32, u32, f64, f64)> {
        let c = read(slf)?;
        Ok((
            c.tree().n(),
            c.tree().outside(),
            c.tree().master_height(),
            c.tree().d0(),
        ))
    }
    /// (triangles in the sample, elements, bytes held by arrays and sampler, by the sampler).
    fn sizes(slf: &Bound<'_, Self>) -> R<(u64, usize, usize, usize)> {
        let c = read(slf)?;
        Ok((
            c.tree().n_in_sample(),
            c.tree().len(),
            c.heap_bytes(),
            c.sampler_bytes(),
        ))
    }
    /// (stress of the next increment, the events' stress or None, increments recorded).
    fn progress(slf: &Bound<'_, Self>) -> R<(f64, Option<f64>, usize)> {
        let c = read(slf)?;
        Ok((
            c.next_stress().map_err(to_py)?,
            c.event_stress(),
            c.record().map_or(0, |r| r.len()),
        ))
    }
    /// A per-element array (parents, children0, children1, digits, flags, coordination,
    /// size_orders), or leaves, initial_triangles, or counts_by_order.
    fn array(slf: &Bound<'_, Self>, py: Python<'_>, name: &str) -> R<PyObject> {
        let c = read(slf)?;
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

    fn split(slf: &Bound<'_, Self>, t: i64) -> R<(u32, u32)> {
        let mut c = write(slf)?;
        let t = idx(&c, t)?;
        c.split(t).map(|s| s.children).map_err(to_py)
    }
    fn neighbours(slf: &Bound<'_, Self>, t: i64) -> R<(Vec<u32>, bool)> {
        let mut c = write(slf)?;
        let t = idx(&c, t)?;
        c.neighbours(t).map_err(to_py)
    }
    fn affected_triangle(slf: &Bound<'_, Self>, t: i64) -> R<Option<u32>> {
        let mut c = write(slf)?;
        let t = idx(&c, t)?;
        c.affected_triangle(t).map_err(to_py)
    }
    fn affected_elements(slf: &Bound<'_, Self>, t: i64) -> R<Vec<u32>> {
        let mut c = write(slf)?;
        let t = idx(&c, t)?;
        c.affected_elements(t).map_err(to_py)
    }
    /// Co-ordination numbers of in-sample triangles by the search (not the stored values).
    fn search_coordination<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        indices: PyReadonlyArray1<'py, i64>,
    ) -> R<Bound<'py, PyArray1<u32>>> {
        let mut c = write(slf)?;
        let idx: Vec<u32> = indices
            .as_slice()?
            .iter()
            .map(|&t| idx(&c, t))
            .collect::<R<_>>()?;
        let core = &mut *c;
        let out = idx
            .iter()
            .map(|&t| core.search_coordination(t))
            .collect::<Result<Vec<u32>, _>>();
        Ok(out.map_err(to_py)?.into_pyarray(py))
    }
    /// (binary string, size order r, size d, orientation) of element t.
    fn element(slf: &Bound<'_, Self>, t: i64) -> R<(String, i64, f64, u8)> {
        let c = read(slf)?;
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
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        indices: PyReadonlyArray1<'py, i64>,
    ) -> R<Bound<'py, PyArray3<f64>>> {
        let c = read(slf)?;
        let checked: Vec<u32> = indices
            .as_slice()?
            .iter()
            .map(|&t| idx(&c, t))
            .collect::<R<_>>()?;
        let tree = c.tree();
        if tree.dimension() == 3 {
            // Kuhn tetrahedra: (k, 4, 3), [x0, x1, x2, x3] in cube sides
            let flat: Vec<f64> = checked
                .iter()
                .flat_map(|&t| crate::kuhn::vertices(tree, t))
                .flatten()
                .collect();
            let arr = Array3::from_shape_vec((checked.len(), 4, 3), flat)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            return Ok(arr.into_pyarray(py));
        }
        let flat: Vec<f64> = checked
            .iter()
            .flat_map(|&t| geometry::vertices(tree, t))
            .flatten()
            .collect();
        let arr = Array3::from_shape_vec((checked.len(), 3, 2), flat)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(arr.into_pyarray(py))
    }
    /// Figure 12 as a picture: (height × width int32 array of the size order
    /// or co-ordination under each pixel, row 0 at y0, −1 outside the sample; in-sample
    /// triangles met). `extent` = (x0, x1, y0, y1), default the whole sample.
    fn raster<'py>(
        slf: &Bound<'py, Self>,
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
        Engine::image(slf, py, extent, |tree, window| {
            rasterise(tree, window, width, height, quantity)
        })
    }
    /// The ink of the triangles' edges: (height × width float32 array of
    /// the area of each pixel covered by strokes `line_width` pixels wide along every
    /// in-sample triangle's edges, row 0 at y0; in-sample triangles met).
    fn edge_coverage<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        width: usize,
        height: usize,
        extent: Option<(f64, f64, f64, f64)>,
        line_width: f64,
    ) -> R<(Bound<'py, PyArray2<f32>>, u64)> {
        Engine::image(slf, py, extent, |tree, window| {
            edge_coverage(tree, window, width, height, line_width)
        })
    }
    /// Figure 12 painted a few triangles at a time (a movie's frames, each over the last), in
    /// place on `keys` (height × width uint64, the working keys of `raster`):
    /// the leaves of the element prefix `..end` among `first..end`, or, given `elements`, those
    /// in-sample leaves. Returns the triangles painted.
    fn paint(
        slf: &Bound<'_, Self>,

        mut keys: PyReadwriteArray2<'_, u64>,
        extent: Option<(f64, f64, f64, f64)>,
        first: usize,
        end: usize,
        elements: Option<PyReadonlyArray1<'_, i64>>,
    ) -> R<u64> {
        let c = read(slf)?;
        let tree = c.tree();
        let window = plane_window(tree, extent)?;
        let (height, width) = keys.as_array().dim();
        let keys = keys.as_slice_mut()?;
        let out = match elements {
            None => paint_prefix(tree, window, (width, height), keys, first, end),
            Some(list) => {
                let checked: Vec<u32> = list
                    .as_slice()?
                    .iter()
                    .map(|&t| idx(&c, t))
                    .collect::<R<_>>()?;
                paint_elements(tree, window, (width, height), keys, &checked)
            }
        };
        out.map_err(to_py)
    }
    /// (threshold x*, critical stress σ_c or None for a triangle not in the sample): quenched.
    fn strength_of(slf: &Bound<'_, Self>, t: i64) -> R<(f64, Option<f64>)> {
        let c = read(slf)?;
        let t = idx(&c, t)?;
        let sigma = (c.tree().flag(t) == IN_SAMPLE)
            .then(|| c.critical_stress(t))
            .transpose();
        Ok((c.threshold(t).map_err(to_py)?, sigma.map_err(to_py)?))
    }
    fn next_critical_stress(slf: &Bound<'_, Self>) -> R<f64> {
        write(slf)?.next_critical_stress().map_err(to_py)
    }
    /// (ln Ps, 1 − Ps) of eq. (1) for size order r, co-ordination c and stress σ, in
    /// material k.
    fn survival(slf: &Bound<'_, Self>, r: i64, c: i64, sigma: f64, k: usize) -> R<(f64, f64)> {
        crate::weibull::check_stress("stress", sigma).map_err(to_py)?;
        let bad = || to_py(Error::parameter("c", "an integer in [3, 2^32 - 1]", c));
        let c = u32::try_from(c).ok().filter(|&c| c >= 3).ok_or_else(bad)?;
        let engine = read(slf)?;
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
    fn initial_stress(slf: &Bound<'_, Self>) -> R<f64> {
        read(slf)?.initial_stress().map_err(to_py)
    }
    fn elements_for(slf: &Bound<'_, Self>, k: i64) -> R<u64> {
        read(slf)?.elements_for(k).map_err(to_py)
    }
    fn reserve_for(slf: &Bound<'_, Self>, k: i64) -> R<()> {
        let mut c = write(slf)?;
        let core = &mut *c;
        core.reserve_for(k).map_err(to_py)
    }
    /// One pass at stress sigma: (candidates, splits per size order, fractured, capped).
    fn fracture_pass<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        sigma: f64,
        max_triangles: i64,
    ) -> R<(u64, Bound<'py, PyArray1<u64>>, u64, bool)> {
        let mut c = write(slf)?;
        let core = &mut *c;
        let out = core.pass(sigma, max_triangles).map_err(to_py)?;
        Ok((
            out.candidates,
            out.splits.into_pyarray(py),
            out.fractured,
            out.capped,
        ))
    }
    /// A whole compression under its stopping rules ([`Stop`]; `until_void_ratio` with eq.
    /// (10)'s `k` and `e0`), in this one call. Each increment runs without the GIL, the
    /// sample borrowed mutably (every other call is refused); after each, with the GIL and
    /// the sample shared (read and saved by anyone, changed by no one), Python's signal
    /// handlers run and `between()` is called (the callbacks). An exception from either ends
    /// the compression there, its record consistent; a KeyboardInterrupt records it as
    /// stopped by "interrupted". Returns (increments made, the rule that stopped it).
    #[pyo3(signature = (
        until_triangles, until_stress, increments, until_void_ratio, k, e0, max_triangles,
        between=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn compress(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        until_triangles: Option<i64>,
        until_stress: Option<f64>,
        increments: Option<i64>,
        until_void_ratio: Option<f64>,
        k: f64,
        e0: f64,
        max_triangles: Option<i64>,
        between: Option<Bound<'_, PyAny>>,
    ) -> R<(u64, &'static str)> {
        // (K and e0 are checked even without the rule: they are eq. (10)'s, whoever reads them)
        crate::compression::check_eq10(k, e0).map_err(to_py)?;
        let rule = until_void_ratio.map(|target| (target, k, e0));
        let stop = Stop::with_void_ratio(
            until_triangles,
            until_stress,
            increments,
            rule,
            max_triangles,
        )
        .map_err(to_py)?;
        let mut run = write(slf)?.start_compression(stop).map_err(to_py)?;
        loop {
            let step = {
                let mut c = write_after_callbacks(slf, py)?;
                let core = &mut **c;
                py.allow_threads(|| core.advance(&mut run)).map_err(to_py)?
            };
            if step.increments > 0 {
                let shared = read(slf)?;
                let called = py.check_signals().and_then(|()| match &between {
                    Some(f) => f.call0().map(drop),
                    None => Ok(()),
                });
                drop(shared);
                if let Err(e) = called {
                    if e.is_instance_of::<PyKeyboardInterrupt>(py) {
                        let interrupted = Some(StopReason::Interrupted);
                        write_after_callbacks(slf, py)?.set_stopped_by(interrupted);
                    }
                    return Err(e);
                }
            }
            if let Some(reason) = step.stopped_by {
                return Ok((run.done, reason.name()));
            }
        }
    }
    /// Record that the last compression was stopped by `name` (a signal that came after its
    /// last increment).
    fn set_stopped_by(slf: &Bound<'_, Self>, name: &str) -> R<()> {
        let reason = StopReason::parse(name).map_err(to_py)?;
        write(slf)?.set_stopped_by(reason);
        Ok(())
    }
    /// `f()` with the sample shared the whole time: no call can change it meanwhile, so
    /// everything `f` reads of it (a save's chunks, a pickle's arrays) is one state.
    fn reading(slf: &Bound<'_, Self>, f: &Bound<'_, PyAny>) -> R<PyObject> {
        let _shared = read(slf)?;
        f.call0().map(Bound::unbind)
    }
    /// Take the state of `other` (a new engine, which gets this one's): refused while any
    /// call uses this sample, as every change is.
    fn assign(slf: &Bound<'_, Self>, other: &Bound<'_, Self>) -> R<()> {
        let mut c = write(slf)?;
        std::mem::swap(&mut c.core, &mut write(other)?.core);
        Ok(())
    }
    /// A new engine as this one was after increment k.
    fn at_increment(slf: &Bound<'_, Self>, k: i64) -> R<Engine> {
        let c = read(slf)?;
        let core = &*c;
        let out = core.at_increment(k).map_err(to_py)?;
        Ok(Engine::wrap(out))
    }
    /// Where each increment's splits end in the split sequence (entry 0: where the record
    /// starts).
    fn increment_ends<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
    ) -> R<Bound<'py, PyArray1<u64>>> {
        Ok(read(slf)?.increment_ends().into_pyarray(py))
    }
    /// A cursor over this engine's increments and the engine it advances (at increment 0).
    fn replay(slf: &Bound<'_, Self>) -> R<(Replay, Engine)> {
        let c = read(slf)?;
        let core = &*c;
        let (cursor, engine) = crate::replay::Replay::start(core, None).map_err(to_py)?;
        Ok((Replay { inner: cursor }, Engine::wrap(engine)))
    }
}

/// [`crate::replay::Replay`]: advances the engine `Engine.replay` made with it.
#[pyclass(module = "fractalcrush._core")]
pub struct Replay {
    inner: crate::replay::Replay,
}

#[pymethods]
impl Replay {
    /// Bring `engine` to increment k (ascending).
    fn advance(slf: &Bound<'_, Self>, engine: &Bound<'_, Engine>, k: i64) -> R<()> {
        let mut cursor = slf.try_borrow_mut().map_err(busy::<PyBorrowMutError>)?;
        let mut c = write(engine)?;
        cursor.inner.advance(&mut c.core, k).map_err(to_py)
    }
    /// Increments replayed so far.
    #[getter]
    fn at(slf: &Bound<'_, Self>) -> R<usize> {
        Ok(slf.try_borrow().map_err(busy::<PyBorrowError>)?.inner.at())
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
