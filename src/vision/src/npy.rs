//! A reader of NumPy `.npy` files (versions 1–3, C order, little-endian
//! `u1` or `f4`): the template library and the models' reference outputs.

use crate::VisionError;

/// An array read from a `.npy` file.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray<T> {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// Elements in C order.
    pub data: Vec<T>,
}

/// Element types this reader understands.
pub trait NpyElement: Sized + Copy {
    /// The dtype string NumPy writes for this type.
    const DESCR: &'static [&'static str];
    /// Size in bytes.
    const SIZE: usize;
    /// Decodes one little-endian element.
    fn from_le(bytes: &[u8]) -> Self;
}

impl NpyElement for u8 {
    const DESCR: &'static [&'static str] = &["|u1", "<u1"];
    const SIZE: usize = 1;
    fn from_le(bytes: &[u8]) -> Self {
        bytes[0]
    }
}

impl NpyElement for f32 {
    const DESCR: &'static [&'static str] = &["<f4"];
    const SIZE: usize = 4;
    fn from_le(bytes: &[u8]) -> Self {
        f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])
    }
}

/// Parses `.npy` bytes holding elements of type `T`.
pub fn parse<T: NpyElement>(bytes: &[u8]) -> Result<NpyArray<T>, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy file (bad magic)".into());
    }
    let (header_len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => {
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(format!("unsupported .npy version {v}")),
    };
    let header = bytes
        .get(start..start + header_len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or("truncated or non-text .npy header")?;
    let field = |key: &str| -> Option<&str> {
        let at = header.find(&format!("'{key}'"))? + key.len() + 2;
        Some(header[at..].trim_start().strip_prefix(':')?.trim_start())
    };
    let descr = field("descr").and_then(|s| s.strip_prefix('\'')?.split('\'').next()).ok_or("no dtype")?;
    if !T::DESCR.contains(&descr) {
        return Err(format!("dtype {descr} where {} was expected", T::DESCR[0]));
    }
    if field("fortran_order").is_none_or(|s| !s.starts_with("False")) {
        return Err("only C-order arrays are supported".into());
    }
    let dims = field("shape").and_then(|s| s.strip_prefix('(')?.split(')').next()).ok_or("no shape")?;
    let shape = dims
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.parse::<usize>().map_err(|e| format!("bad dimension {d:?}: {e}")))
        .collect::<Result<Vec<_>, _>>()?;
    let count = shape.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d)).ok_or("shape overflows")?;
    let body = &bytes[start + header_len..];
    if body.len() != count * T::SIZE {
        return Err(format!(
            "shape {shape:?} needs {} bytes of data, file has {}",
            count * T::SIZE,
            body.len()
        ));
    }
    let data = body.chunks_exact(T::SIZE).map(T::from_le).collect();
    Ok(NpyArray { shape, data })
}

/// Reads a `.npy` file holding elements of type `T`.
pub fn read<T: NpyElement>(path: &std::path::Path) -> Result<NpyArray<T>, VisionError> {
    let bytes = std::fs::read(path)
        .map_err(|e| VisionError::ModelFile { path: path.to_path_buf(), reason: e.to_string() })?;
    parse(&bytes).map_err(|reason| VisionError::ModelFile { path: path.to_path_buf(), reason })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(descr: &str, shape: &str, body: &[u8]) -> Vec<u8> {
        let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(body);
        out
    }

    #[test]
    fn reads_u8_and_f32_arrays() {
        let a = parse::<u8>(&npy("|u1", "(2, 3)", &[1, 2, 3, 4, 5, 6])).expect("u8");
        assert_eq!((a.shape, a.data), (vec![2, 3], vec![1, 2, 3, 4, 5, 6]));
        let body: Vec<u8> = [1.5f32, -2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let b = parse::<f32>(&npy("<f4", "(2,)", &body)).expect("f32");
        assert_eq!((b.shape, b.data), (vec![2], vec![1.5, -2.0]));
    }

    #[test]
    fn rejects_wrong_dtype_short_data_and_garbage() {
        assert!(parse::<f32>(&npy("|u1", "(2,)", &[1, 2])).is_err());
        assert!(parse::<u8>(&npy("|u1", "(3,)", &[1, 2])).is_err());
        assert!(parse::<u8>(b"PNG not npy").is_err());
        assert!(parse::<u8>(&npy("|u1", "(a,)", &[1])).is_err());
        let mut fortran = npy("|u1", "(1,)", &[1]);
        let at = fortran.windows(5).position(|w| w == b"False").expect("flag");
        fortran[at..at + 5].copy_from_slice(b"True ");
        assert!(parse::<u8>(&fortran).is_err());
    }
}
