//! Finding and loading the ONNX Runtime shared library.
//!
//! Nothing is downloaded at run time. The library is looked for, in order, at
//! `$ORT_DYLIB_PATH`; beside the running executable; in `../lib` next to it
//! (the Docker image's layout); and in the checkout's `.onnxruntime/`, where
//! `bash deploy/install-onnxruntime.sh` puts it.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;

use crate::VisionError;

/// The ONNX Runtime release the `ort` bindings are built against.
pub const ORT_VERSION: &str = "1.32.0";

/// File name of the library on Linux.
pub const LIBRARY_NAME: &str = "libonnxruntime.so.1.32.0";

/// Every place the library is looked for, in order.
pub fn candidate_paths() -> Vec<PathBuf> {
    let mut paths = Vec::new();
    if let Some(explicit) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        paths.push(PathBuf::from(explicit));
    }
    if let Some(dir) = std::env::current_exe().ok().as_deref().and_then(Path::parent) {
        paths.push(dir.join(LIBRARY_NAME));
        paths.push(dir.join("../lib").join(LIBRARY_NAME));
    }
    paths.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.onnxruntime").join(LIBRARY_NAME));
    paths
}

/// The first existing library among [`candidate_paths`].
pub fn locate() -> Result<PathBuf, VisionError> {
    let searched = candidate_paths();
    searched.iter().find(|p| p.is_file()).cloned().ok_or(VisionError::RuntimeMissing { searched })
}

static ENVIRONMENT: OnceLock<Result<Environment, String>> = OnceLock::new();

/// The process-wide ONNX Runtime environment, loading the library on first use.
///
/// A failure is remembered: later calls report the same error without retrying,
/// since a process cannot load a second copy of the library.
pub fn environment() -> Result<&'static Environment, VisionError> {
    let path = locate()?;
    let result = ENVIRONMENT.get_or_init(|| {
        let builder = ort::init_from(&path).map_err(|e| e.to_string())?;
        builder.with_name("latentpick").build().map_err(|e| e.to_string())
    });
    result.as_ref().map_err(|reason| VisionError::RuntimeLoad { path, reason: reason.clone() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_environment_variable_is_tried_first_and_a_miss_names_the_setup_command() {
        // No other test of this binary reads the variable.
        std::env::set_var("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so");
        let paths = candidate_paths();
        std::env::remove_var("ORT_DYLIB_PATH");
        assert_eq!(paths[0], PathBuf::from("/nonexistent/libonnxruntime.so"));
        assert!(paths.iter().any(|p| p.ends_with(Path::new(".onnxruntime").join(LIBRARY_NAME))));
        let message = VisionError::RuntimeMissing { searched: paths }.to_string();
        assert!(message.contains("bash deploy/install-onnxruntime.sh"), "{message}");
        assert!(message.contains("/nonexistent/libonnxruntime.so"), "{message}");
    }
}
