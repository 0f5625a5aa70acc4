//! A minimal writer of NumPy `.npy` files (format 1.0, little-endian f32),
//! so score maps can be compared with OpenCV from Python.

use std::io::Write;

/// Writes a row-major `height x width` array of `f32`.
pub fn write_f32(mut out: impl Write, width: usize, height: usize, data: &[f32]) -> std::io::Result<()> {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({height}, {width}), }}");
    // Magic (6) + version (2) + header length (2) + header + '\n' is a multiple of 64.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    header.push('\n');
    out.write_all(b"\x93NUMPY\x01\x00")?;
    let len = u16::try_from(header.len()).map_err(std::io::Error::other)?;
    out.write_all(&len.to_le_bytes())?;
    out.write_all(header.as_bytes())?;
    for v in data {
        out.write_all(&v.to_le_bytes())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn header_is_aligned_and_data_follows() {
        let mut buf = Vec::new();
        super::write_f32(&mut buf, 3, 2, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).expect("in memory");
        let header_len = u16::from_le_bytes([buf[8], buf[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        assert_eq!(buf.len(), 10 + header_len + 6 * 4);
        let text = String::from_utf8_lossy(&buf[10..10 + header_len]);
        assert!(text.contains("'shape': (2, 3)"));
        assert_eq!(&buf[10 + header_len..10 + header_len + 4], &1.0f32.to_le_bytes());
    }
}
