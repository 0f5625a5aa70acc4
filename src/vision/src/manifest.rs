//! `models/manifest.json`: which file plays which role, and its SHA-256.

use std::path::{Path, PathBuf};

use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::VisionError;

/// What a model file is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// YOLOv8n, one class.
    Detector,
    /// VAE decoder: latents to templates.
    Decoder,
    /// VAE encoder: templates to posterior mean and log-variance.
    Encoder,
    /// Stored crops for the linear-search baseline.
    TemplateLibrary,
}

impl Role {
    /// The role's name in the manifest.
    pub fn name(self) -> &'static str {
        match self {
            Role::Detector => "detector",
            Role::Decoder => "decoder",
            Role::Encoder => "encoder",
            Role::TemplateLibrary => "template_library",
        }
    }
}

/// One file of the manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// What the file is for.
    pub role: Role,
    /// Absolute path (the manifest's relative path joined to its folder).
    pub path: PathBuf,
    /// Expected SHA-256, lower-case hex.
    pub sha256: String,
    /// Shape of the first input as recorded (`None` for a symbolic dimension).
    pub input_shape: Vec<Option<usize>>,
}

/// The templates' pixels per millimetre when the manifest does not say:
/// the scale of the paper style's 640×480 frames, where the first VAE's
/// crops were cut.
pub const DEFAULT_TEMPLATE_PIXELS_PER_MM: f64 = 3.4;

/// The parsed manifest of a models folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The folder holding the manifest and the files.
    pub dir: PathBuf,
    entries: Vec<Entry>,
    /// Pixels per millimetre of the VAE's templates (the decoder entry's
    /// `template_pixels_per_mm`): a frame of `p` pixels per millimetre is
    /// matched at scale `p / template_pixels_per_mm`.
    pub template_pixels_per_mm: f64,
}

impl Manifest {
    /// Reads `dir/manifest.json`.
    pub fn load(dir: &Path) -> Result<Self, VisionError> {
        let path = dir.join("manifest.json");
        let bad = |reason: String| VisionError::Manifest { path: path.clone(), reason };
        let text = std::fs::read_to_string(&path).map_err(|e| bad(e.to_string()))?;
        let json: Value = serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
        let models = json["models"].as_array().ok_or_else(|| bad("no \"models\" list".into()))?;
        let mut entries = Vec::new();
        let mut template_pixels_per_mm = DEFAULT_TEMPLATE_PIXELS_PER_MM;
        for (i, m) in models.iter().enumerate() {
            if let Some(ppm) = m["template_pixels_per_mm"].as_f64() {
                if !(ppm.is_finite() && ppm > 0.0) {
                    return Err(bad(format!("model {i}: template_pixels_per_mm {ppm} is not positive")));
                }
                template_pixels_per_mm = ppm;
            }
            let text_field = |key: &str| {
                m[key].as_str().ok_or_else(|| bad(format!("model {i} has no string field \"{key}\"")))
            };
            let role = match text_field("role")? {
                "detector" => Role::Detector,
                "decoder" => Role::Decoder,
                "encoder" => Role::Encoder,
                "template_library" => Role::TemplateLibrary,
                _ => continue, // roles added later are not ours to load
            };
            let input_shape = m["inputs"][0]["shape"]
                .as_array()
                .map(|dims| dims.iter().map(|d| d.as_u64().map(|v| v as usize)).collect())
                .unwrap_or_default();
            entries.push(Entry {
                role,
                path: dir.join(text_field("path")?),
                sha256: text_field("sha256")?.to_ascii_lowercase(),
                input_shape,
            });
        }
        Ok(Self { dir: dir.to_path_buf(), entries, template_pixels_per_mm })
    }

    /// The entry for `role`, or an error naming the manifest.
    pub fn entry(&self, role: Role) -> Result<&Entry, VisionError> {
        self.entries.iter().find(|e| e.role == role).ok_or_else(|| VisionError::Manifest {
            path: self.dir.join("manifest.json"),
            reason: format!("no \"{}\" model listed", role.name()),
        })
    }

    /// Reads an entry's file and checks its SHA-256; returns the bytes.
    pub fn read_verified(&self, role: Role) -> Result<Vec<u8>, VisionError> {
        let entry = self.entry(role)?;
        let bytes = std::fs::read(&entry.path)
            .map_err(|e| VisionError::ModelFile { path: entry.path.clone(), reason: e.to_string() })?;
        let actual = sha256_hex(&bytes);
        if actual != entry.sha256 {
            return Err(VisionError::Checksum {
                path: entry.path.clone(),
                expected: entry.sha256.clone(),
                actual,
            });
        }
        Ok(bytes)
    }
}

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(manifest: &str, files: &[(&str, &[u8])]) -> tempfile::TempDir {
        let dir = tempfile::tempdir().expect("temp dir");
        std::fs::write(dir.path().join("manifest.json"), manifest).expect("write manifest");
        for (name, bytes) in files {
            std::fs::write(dir.path().join(name), bytes).expect("write file");
        }
        dir
    }

    #[test]
    fn a_listed_file_with_the_right_digest_reads_back() {
        let digest = sha256_hex(b"weights");
        let json = format!(
            r#"{{"models": [{{"role": "decoder", "path": "d.onnx", "sha256": "{digest}",
                "inputs": [{{"name": "z", "shape": ["N", 4]}}]}}, {{"role": "future", "path": "x"}}]}}"#
        );
        let dir = folder(&json, &[("d.onnx", b"weights")]);
        let m = Manifest::load(dir.path()).expect("manifest");
        assert_eq!(m.entry(Role::Decoder).expect("decoder").input_shape, vec![None, Some(4)]);
        assert_eq!(m.read_verified(Role::Decoder).expect("bytes"), b"weights");
        let missing = m.entry(Role::Detector).expect_err("no detector");
        assert!(missing.to_string().contains("no \"detector\" model listed"), "{missing}");
    }

    #[test]
    fn a_changed_file_fails_its_checksum() {
        let json = format!(
            r#"{{"models": [{{"role": "encoder", "path": "e.onnx", "sha256": "{}"}}]}}"#,
            sha256_hex(b"original")
        );
        let dir = folder(&json, &[("e.onnx", b"tampered")]);
        let err =
            Manifest::load(dir.path()).expect("manifest").read_verified(Role::Encoder).expect_err("corrupt");
        assert!(matches!(err, VisionError::Checksum { .. }), "{err}");
    }

    #[test]
    fn malformed_manifests_say_what_is_wrong() {
        for (json, needle) in [
            ("not json", "not JSON"),
            (r#"{"files": []}"#, "no \"models\" list"),
            (r#"{"models": [{"role": "decoder"}]}"#, "no string field \"path\""),
        ] {
            let dir = folder(json, &[]);
            let err = Manifest::load(dir.path()).expect_err(json);
            assert!(err.to_string().contains(needle), "{err}");
        }
        let empty = tempfile::tempdir().expect("temp dir");
        assert!(Manifest::load(empty.path()).is_err());
    }
}
