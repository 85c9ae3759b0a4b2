//! `farm_dataset._native`: the Rust [`Loader`] as a Python extension module. Order, rank
//! partitioning, resume, checksum checks and tensor decoding are the trainer crate's own; this
//! module hands its samples to numpy without copying them (the loader decodes a sample's views
//! into one buffer; no per-pixel Python work) and its errors into Python exceptions. The Python package (`python/farm_dataset/`) wraps it.

use std::sync::Mutex;

use numpy::ndarray::{Array3, Array4};
use numpy::{IntoPyArray, PyArray3, PyArray4};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

use farm_dataset::Location;
use farm_trainer::loader::{EpochIter, Loader as RustLoader, LoaderConfig, LoaderState};
use farm_trainer::resize::ViewFit;
use farm_trainer::tensor::CHANNELS;
use farm_trainer::TrainerError;

create_exception!(
    _native,
    FarmError,
    PyException,
    "A farm dataset could not be read: unfinished, damaged (the message names the file), or unreachable."
);

/// A bad argument is a `ValueError` naming it; anything the data did is a [`FarmError`].
fn to_py(e: TrainerError) -> PyErr {
    match e {
        TrainerError::Config { .. } => PyValueError::new_err(e.to_string()),
        other => FarmError::new_err(other.to_string()),
    }
}

/// One split of a dataset, opened with a fixed seed, rank and world.
#[pyclass(module = "farm_dataset._native", frozen)]
struct Loader {
    inner: RustLoader,
    manifest_json: String,
    /// Views per sample and view size the iterators yield.
    fit: ViewFit,
}

#[pymethods]
impl Loader {
    #[new]
    #[pyo3(signature = (location, split, seed, rank, world, buffer, verify, threads, views=None, size=None, cache_mib=0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        location: &str,
        split: &str,
        seed: u64,
        rank: u64,
        world: u64,
        buffer: u64,
        verify: bool,
        threads: usize,
        views: Option<usize>,
        size: Option<(usize, usize)>,
        cache_mib: u64,
    ) -> PyResult<Self> {
        let fit = ViewFit { views, size };
        fit.validate().map_err(to_py)?;
        let cfg = LoaderConfig {
            split: split.to_string(),
            seed,
            buffer,
            rank,
            world,
            threads,
            verify_sha256: verify,
            cache_mib,
        };
        py.detach(|| {
            let root = Location::parse(location)
                .map_err(|e| PyValueError::new_err(format!("path_or_url: {e}")))?;
            let inner = RustLoader::open_at(&root, cfg).map_err(to_py)?;
            // The manifest the loader read: one read (one GET on object storage), not two.
            let manifest_json = serde_json::to_string(inner.manifest())
                .map_err(|e| FarmError::new_err(format!("manifest: {e}")))?;
            Ok(Loader {
                inner,
                manifest_json,
                fit,
            })
        })
    }

    /// Samples this rank yields per epoch.
    fn per_rank(&self) -> u64 {
        self.inner.per_rank()
    }

    /// Scenarios in the split.
    fn total(&self) -> u64 {
        self.inner.total()
    }

    /// The extraction model behind the directional labels.
    fn extraction_model(&self) -> String {
        self.inner.extraction_model().to_string()
    }

    /// The manifest, as JSON.
    fn manifest_json(&self) -> String {
        self.manifest_json.clone()
    }

    /// Streams epoch `epoch` from its start.
    fn epoch(&self, py: Python<'_>, epoch: u64) -> PyResult<Epoch> {
        let it = py.detach(|| self.inner.epoch(epoch)).map_err(to_py)?;
        Ok(Epoch::new(it, self.fit))
    }

    /// Streams the rest of the epoch a state (from `Epoch.state_json`) was taken in.
    fn resume(&self, py: Python<'_>, state_json: &str) -> PyResult<Epoch> {
        let state: LoaderState = serde_json::from_str(state_json)
            .map_err(|e| PyValueError::new_err(format!("state: {e}")))?;
        let it = py.detach(|| self.inner.resume(&state)).map_err(to_py)?;
        Ok(Epoch::new(it, self.fit))
    }
}

/// One epoch of one rank: an iterator of samples.
#[pyclass(module = "farm_dataset._native", frozen)]
struct Epoch {
    // The GIL is released while a sample is awaited, so the iterator sits behind a lock of its
    // own (a pyclass must be Sync).
    inner: Mutex<EpochIter>,
    /// What every sample is fitted to before it is yielded.
    fit: ViewFit,
}

impl Epoch {
    fn new(it: EpochIter, fit: ViewFit) -> Self {
        Epoch {
            inner: Mutex::new(it),
            fit,
        }
    }

    fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, EpochIter>> {
        self.inner.lock().map_err(|_| {
            FarmError::new_err("the reader failed earlier (a panic in another thread)")
        })
    }
}

/// What `__next__` hands the Python wrapper: the label (JSON), RGB-D-M `[V, 5, H, W]`, effect
/// masks `[V, H, W]`, the shard, the position in it and in the epoch's global order.
type Item<'py> = (
    String,
    Bound<'py, PyArray4<f32>>,
    Bound<'py, PyArray3<f32>>,
    String,
    u64,
    u64,
);

#[pymethods]
impl Epoch {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&self, py: Python<'py>) -> PyResult<Option<Item<'py>>> {
        let next = py.detach(|| -> PyResult<_> {
            let mut it = self.lock()?;
            let Some(s) = it.next() else {
                return Ok(None);
            };
            // Views chosen and resized here, off the GIL, in the reader's own thread.
            let s = s.and_then(|s| self.fit.apply(s)).map_err(to_py)?;
            let label = serde_json::to_string(&s.label)
                .map_err(|e| FarmError::new_err(format!("label: {e}")))?;
            // The loader decodes every view into one buffer: numpy takes it over, no copy.
            let v = s.view_count();
            let rgbdm = Array4::from_shape_vec((v, CHANNELS, s.height, s.width), s.rgbdm)
                .map_err(|e| FarmError::new_err(format!("views: {e}")))?;
            let effect = Array3::from_shape_vec((v, s.height, s.width), s.effect)
                .map_err(|e| FarmError::new_err(format!("effect: {e}")))?;
            Ok(Some((
                label,
                rgbdm,
                effect,
                s.shard,
                s.index,
                s.global_position,
            )))
        })?;
        Ok(next.map(|(label, rgbdm, effect, shard, index, global)| {
            (
                label,
                rgbdm.into_pyarray(py),
                effect.into_pyarray(py),
                shard,
                index,
                global,
            )
        }))
    }

    /// Where this iterator stands, as JSON: resume from it to get exactly the rest.
    fn state_json(&self) -> PyResult<String> {
        let state = self.lock()?.state();
        serde_json::to_string(&state).map_err(|e| FarmError::new_err(format!("state: {e}")))
    }

    /// Samples left in the epoch for this rank.
    fn remaining(&self) -> PyResult<u64> {
        Ok(self.lock()?.remaining())
    }
}

/// The module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Loader>()?;
    m.add_class::<Epoch>()?;
    m.add("FarmError", m.py().get_type::<FarmError>())?;
    Ok(())
}
