//! Loading the shipped models: manifest, checksums, session pools.

use std::path::{Path, PathBuf};

use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;

use crate::manifest::{Manifest, Role};
use crate::pool::SessionPool;
use crate::{runtime, Decoder, Detector, Encoder, TemplateLibrary, VisionError};

/// Where the models run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Device {
    /// ONNX Runtime's CPU execution provider (the default, and what the
    /// shipped library from PyPI's `onnxruntime` wheel has).
    #[default]
    Cpu,
    /// ONNX Runtime's CUDA execution provider on GPU `device_id`. Needs this
    /// crate's `cuda` feature and the GPU build of the library (PyPI's
    /// `onnxruntime-gpu` wheel) with CUDA and cuDNN on the machine; loading
    /// fails, rather than falling back to the CPU, when any is missing.
    Cuda {
        /// CUDA device ordinal.
        device_id: i32,
    },
}

impl std::str::FromStr for Device {
    type Err = String;

    /// `cpu`, `cuda` (device 0) or `cuda:N`.
    fn from_str(text: &str) -> Result<Self, String> {
        match text.trim() {
            "cpu" => Ok(Device::Cpu),
            "cuda" => Ok(Device::Cuda { device_id: 0 }),
            other => other
                .strip_prefix("cuda:")
                .and_then(|n| n.parse::<i32>().ok())
                .filter(|n| *n >= 0)
                .map(|device_id| Device::Cuda { device_id })
                .ok_or_else(|| format!("device {other:?}: use cpu, cuda or cuda:N")),
        }
    }
}

/// How many sessions each model gets, how many threads each session uses,
/// and where they run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionOptions {
    /// Sessions per model: how many callers can run that model at once.
    pub sessions: usize,
    /// ONNX Runtime intra-op threads per session.
    pub intra_threads: usize,
    /// CPU or a CUDA GPU.
    pub device: Device,
    /// ONNX Runtime's CPU memory arena: on, each session keeps the largest
    /// blocks it has needed (its RSS follows the largest decoder batch and
    /// stays there); off, tensors are allocated and freed per run. The
    /// server's `--cpu-arena` sets it; the soak benchmark
    /// (`src/server/examples/soak.rs`) measures both.
    pub cpu_arena: bool,
}

impl Default for SessionOptions {
    /// One session per model using every core: the lowest latency for one
    /// caller. A server with many concurrent callers does better with more
    /// sessions of fewer threads each.
    fn default() -> Self {
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        Self { sessions: 1, intra_threads: cores, device: Device::Cpu, cpu_arena: true }
    }
}

impl SessionOptions {
    fn validate(&self) -> Result<(), VisionError> {
        if self.sessions == 0 || self.intra_threads == 0 || self.sessions > 64 || self.intra_threads > 256 {
            return Err(VisionError::Input(format!(
                "session options {self:?}: sessions must be 1..=64 and intra_threads 1..=256"
            )));
        }
        Ok(())
    }
}

/// The folder of shipped models in this checkout (`<repo>/models`).
pub fn default_models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

/// Builds `options.sessions` sessions of one model from its verified bytes.
pub(crate) fn session_pool(
    manifest: &Manifest,
    role: Role,
    options: &SessionOptions,
) -> Result<SessionPool<Session>, VisionError> {
    options.validate()?;
    let env = runtime::environment()?;
    let bytes = manifest.read_verified(role)?;
    let model = role.name();
    let sessions = (0..options.sessions)
        .map(|_| {
            let failed = |e: ort::Error<_>| VisionError::ort(model, e);
            let builder = Session::builder(env).map_err(|e| VisionError::ort(model, e))?;
            with_device(builder, options, model)?
                .with_optimization_level(GraphOptimizationLevel::All)
                .map_err(failed)?
                .with_intra_threads(options.intra_threads)
                .map_err(failed)?
                .with_intra_op_spinning(false)
                .map_err(failed)?
                .commit_from_memory(&bytes)
                .map_err(|e| VisionError::ort(model, e))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(SessionPool::new(sessions))
}

/// Registers the execution provider for `options.device`; the CPU needs none
/// unless its arena is off, and without the `cuda` feature only the CPU is
/// available.
fn with_device(
    builder: ort::session::builder::SessionBuilder,
    options: &SessionOptions,
    model: &'static str,
) -> Result<ort::session::builder::SessionBuilder, VisionError> {
    let device = options.device;
    match device {
        Device::Cpu if options.cpu_arena => Ok(builder),
        Device::Cpu => builder
            .with_execution_providers([ort::ep::CPU::default().with_arena_allocator(false).build()])
            .map_err(|e| VisionError::ort(model, e)),
        #[cfg(feature = "cuda")]
        Device::Cuda { device_id } => builder
            .with_execution_providers([ort::ep::CUDA::default()
                .with_device_id(device_id)
                .build()
                .error_on_failure()])
            .map_err(|e| VisionError::ort(model, e)),
        #[cfg(not(feature = "cuda"))]
        Device::Cuda { .. } => Err(VisionError::Input(format!(
            "{model}: {device:?} asked for, but this build has no CUDA support (rebuild with --features cuda)"
        ))),
    }
}

/// Every shipped model, loaded and ready.
#[derive(Debug)]
pub struct Models {
    /// YOLOv8n.
    pub detector: Detector,
    /// VAE decoder.
    pub decoder: Decoder,
    /// VAE encoder.
    pub encoder: Encoder,
    /// Crops of the linear-search baseline.
    pub library: TemplateLibrary,
    /// Pixels per millimetre of the templates ([`Manifest::template_pixels_per_mm`]).
    pub template_pixels_per_mm: f64,
}

impl Models {
    /// Runs `f` once per session index with only that session of each model
    /// free, so that a warm-up run by `f` reaches every session (each keeps
    /// its own memory arena and kernel choices); stops at the first error.
    pub fn on_each_session<E>(&self, mut f: impl FnMut() -> Result<(), E>) -> Result<(), E> {
        let mut detectors = self.detector.pool().hold_all();
        let mut decoders = self.decoder.pool().hold_all();
        let mut encoders = self.encoder.pool().hold_all();
        let sessions = detectors.len().max(decoders.len()).max(encoders.len());
        for i in 0..sessions {
            detectors.alone(i, || decoders.alone(i, || encoders.alone(i, &mut f)))?;
        }
        Ok(())
    }

    /// Loads every model listed in `dir/manifest.json`, checking each file's SHA-256.
    pub fn load(dir: &Path, options: SessionOptions) -> Result<Self, VisionError> {
        let manifest = Manifest::load(dir)?;
        Ok(Self {
            detector: Detector::from_manifest(&manifest, options)?,
            decoder: Decoder::from_manifest(&manifest, options)?,
            encoder: Encoder::from_manifest(&manifest, options)?,
            library: TemplateLibrary::from_manifest(&manifest)?,
            template_pixels_per_mm: manifest.template_pixels_per_mm,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_parse() {
        assert_eq!("cpu".parse::<Device>(), Ok(Device::Cpu));
        assert_eq!("cuda".parse::<Device>(), Ok(Device::Cuda { device_id: 0 }));
        assert_eq!("cuda:1".parse::<Device>(), Ok(Device::Cuda { device_id: 1 }));
        assert!("cuda:-1".parse::<Device>().is_err());
        assert!("gpu".parse::<Device>().is_err());
    }

    #[cfg(not(feature = "cuda"))]
    #[test]
    fn a_cpu_build_refuses_cuda_before_touching_the_runtime() {
        // Fails at session creation with a message that says what to do;
        // the CPU path is covered by every model test.
        let options = SessionOptions {
            sessions: 1,
            intra_threads: 1,
            device: Device::Cuda { device_id: 0 },
            cpu_arena: true,
        };
        let dir = default_models_dir();
        match Models::load(&dir, options) {
            Err(e) => assert!(e.to_string().contains("--features cuda"), "{e}"),
            Ok(_) => panic!("a CPU-only build loaded models on CUDA"),
        }
    }
}
