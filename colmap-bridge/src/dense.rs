//! COLMAP dense-workspace files: depth and normal maps
//! (`stereo/depth_maps/*.bin`, `stereo/normal_maps/*.bin`) and the fused
//! cloud's visibility (`fused.ply.vis`).
//!
//! Array format (`colmap/mvs/mat.h`, `Mat<float>::Read/Write`): an ASCII
//! header `width&height&channels&`, then `width·height·channels` little-
//! endian `f32`, channel-planar: value `(row, col, ch)` is at index
//! `ch·width·height + row·width + col` (each channel a row-major plane).
//!
//! Visibility format (`colmap/mvs/fusion.cc`): `u64` point count, then per
//! point a `u32` count and that many `u32` image indices (indices into the
//! dense workspace's images, in its `sparse/` model's image order).

use std::path::Path;

use plantscan_core::{Error, FormatProblem, Result};

/// Largest header a valid array file can have (three 20-digit numbers and
/// three `&`).
const MAX_HEADER: usize = 3 * 20 + 3;

/// A depth map (1 channel) or normal map (3 channels).
#[derive(Debug, Clone, PartialEq)]
pub struct DenseArray {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Channels.
    pub channels: usize,
    /// Values, channel-planar, each plane row-major.
    pub data: Vec<f32>,
}

impl DenseArray {
    /// A zero-filled array; `None` if the size overflows.
    pub fn zeros(width: usize, height: usize, channels: usize) -> Option<DenseArray> {
        let n = width.checked_mul(height)?.checked_mul(channels)?;
        Some(DenseArray {
            width,
            height,
            channels,
            data: vec![0.0; n],
        })
    }
    fn index(&self, row: usize, col: usize, ch: usize) -> Option<usize> {
        (row < self.height && col < self.width && ch < self.channels)
            .then(|| ch * self.width * self.height + row * self.width + col)
    }
    /// Value at `(row, col, ch)`, `None` outside.
    pub fn get(&self, row: usize, col: usize, ch: usize) -> Option<f32> {
        self.index(row, col, ch).map(|i| self.data[i])
    }
    /// Sets the value at `(row, col, ch)`; false outside.
    pub fn set(&mut self, row: usize, col: usize, ch: usize, v: f32) -> bool {
        match self.index(row, col, ch) {
            Some(i) => {
                self.data[i] = v;
                true
            }
            None => false,
        }
    }
    /// The file bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut o = format!("{}&{}&{}&", self.width, self.height, self.channels).into_bytes();
        o.reserve(self.data.len() * 4);
        for v in &self.data {
            o.extend_from_slice(&v.to_le_bytes());
        }
        o
    }
}

/// Parses a COLMAP array file.
pub fn parse_array(bytes: &[u8], path: &Path) -> Result<DenseArray> {
    let bad = |p: FormatProblem, d: String| Error::format(path, p, d);
    let mut dims = [0usize; 3];
    let mut pos = 0;
    for (k, d) in dims.iter_mut().enumerate() {
        let start = pos;
        while pos < bytes.len() && pos < MAX_HEADER && bytes[pos].is_ascii_digit() {
            pos += 1;
        }
        if pos == start || pos >= bytes.len() || bytes[pos] != b'&' {
            return Err(bad(
                FormatProblem::BadHeader,
                format!(
                    "expected header `width&height&channels&`, field {} is not a number followed by `&`",
                    k + 1
                ),
            ));
        }
        let s = std::str::from_utf8(&bytes[start..pos]).unwrap_or("");
        *d = s.parse().map_err(|_| {
            bad(
                FormatProblem::TooLarge,
                format!("header field {} `{s}` is too large", k + 1),
            )
        })?;
        pos += 1;
    }
    let [width, height, channels] = dims;
    let body = bytes.len() - pos;
    let n = width
        .checked_mul(height)
        .and_then(|v| v.checked_mul(channels))
        .filter(|n| n.checked_mul(4).is_some());
    let Some(n) = n else {
        return Err(bad(
            FormatProblem::TooLarge,
            format!("{width}×{height}×{channels} overflows"),
        ));
    };
    if n * 4 != body {
        return Err(bad(
            if n * 4 > body {
                FormatProblem::Truncated
            } else {
                FormatProblem::HeaderBodyMismatch
            },
            format!(
                "header says {width}×{height}×{channels} floats ({} bytes), the body has {body} bytes",
                n * 4
            ),
        ));
    }
    let data = bytes[pos..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(DenseArray {
        width,
        height,
        channels,
        data,
    })
}

/// Reads a COLMAP array file (depth or normal map).
pub fn read_array(path: &Path) -> Result<DenseArray> {
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_array(&b, path)
}

/// Parses `fused.ply.vis`: for every fused point, the dense-workspace image
/// indices that see it.
pub fn parse_vis(bytes: &[u8], path: &Path) -> Result<Vec<Vec<u32>>> {
    let err = |p: FormatProblem, d: String| Error::format(path, p, d);
    if bytes.len() < 8 {
        return Err(err(
            FormatProblem::Truncated,
            "shorter than the 8-byte point count".into(),
        ));
    }
    let mut pos = 8;
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap_or([0; 8]));
    if n > ((bytes.len() - 8) / 4) as u64 {
        return Err(err(
            FormatProblem::TooLarge,
            format!(
                "point count {n}, but the {} bytes left hold at most {}",
                bytes.len() - 8,
                (bytes.len() - 8) / 4
            ),
        ));
    }
    let u32_at = |p: usize| -> Option<u32> {
        bytes
            .get(p..p + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    };
    let mut out = Vec::with_capacity(n as usize);
    for i in 0..n {
        let Some(k) = u32_at(pos) else {
            return Err(err(
                FormatProblem::Truncated,
                format!("point {} of {n}: file ends before its image count", i + 1),
            ));
        };
        pos += 4;
        let k = k as usize;
        if k > (bytes.len() - pos) / 4 {
            return Err(err(
                FormatProblem::Truncated,
                format!(
                    "point {} of {n}: {k} images claimed, {} bytes left",
                    i + 1,
                    bytes.len() - pos
                ),
            ));
        }
        let ids = bytes[pos..pos + 4 * k]
            .chunks_exact(4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
            .collect();
        pos += 4 * k;
        out.push(ids);
    }
    if pos != bytes.len() {
        return Err(err(
            FormatProblem::HeaderBodyMismatch,
            format!("{} bytes after the last of {n} points", bytes.len() - pos),
        ));
    }
    Ok(out)
}

/// Reads `fused.ply.vis`.
pub fn read_vis(path: &Path) -> Result<Vec<Vec<u32>>> {
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_vis(&b, path)
}

/// The bytes of a `fused.ply.vis` file.
pub fn vis_bytes(vis: &[Vec<u32>]) -> Vec<u8> {
    let mut o = Vec::with_capacity(8 + vis.iter().map(|v| 4 + 4 * v.len()).sum::<usize>());
    o.extend_from_slice(&(vis.len() as u64).to_le_bytes());
    for v in vis {
        o.extend_from_slice(&(v.len() as u32).to_le_bytes());
        for i in v {
            o.extend_from_slice(&i.to_le_bytes());
        }
    }
    o
}
