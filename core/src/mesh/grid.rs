//! Brick-sparse integer lattice: a dense table of 8³ bricks over the
//! lattice, each allocated brick holding 512 `u32` slots. Used for the node
//! and cell sets of the adaptive octree levels: lookups are two array reads
//! and a few shifts, memory grows with the occupied bricks only.

/// Empty slot / absent entry.
pub(crate) const NONE: u32 = u32::MAX;

const B: u32 = 8;
const BS: usize = 512;

/// A map from lattice points `0..n` (per axis) to `u32` values.
#[derive(Debug, Clone)]
pub(crate) struct Sparse {
    n: u32,
    nb: u32,
    map: Vec<u32>,
    slots: Vec<u32>,
}

impl Sparse {
    /// An empty map over `n³` lattice points.
    pub(crate) fn new(n: u32) -> Sparse {
        let nb = n.div_ceil(B);
        Sparse {
            n,
            nb,
            map: vec![NONE; (nb as usize).pow(3)],
            slots: Vec::new(),
        }
    }

    #[inline]
    fn brick(&self, x: u32, y: u32, z: u32) -> usize {
        (((z / B) * self.nb + y / B) * self.nb + x / B) as usize
    }

    #[inline]
    fn local(x: u32, y: u32, z: u32) -> usize {
        (((z % B) << 6) | ((y % B) << 3) | (x % B)) as usize
    }

    /// Value at `(x, y, z)`, [`NONE`] when absent or out of range.
    #[inline]
    pub(crate) fn get(&self, x: i64, y: i64, z: i64) -> u32 {
        let n = self.n as i64;
        if x < 0 || y < 0 || z < 0 || x >= n || y >= n || z >= n {
            return NONE;
        }
        let (x, y, z) = (x as u32, y as u32, z as u32);
        let b = self.map[self.brick(x, y, z)];
        if b == NONE {
            NONE
        } else {
            self.slots[b as usize * BS + Self::local(x, y, z)]
        }
    }

    /// Sets `(x, y, z)` (in range) to `v`; returns the previous value.
    #[inline]
    pub(crate) fn set(&mut self, x: u32, y: u32, z: u32, v: u32) -> u32 {
        debug_assert!(x < self.n && y < self.n && z < self.n);
        let bi = self.brick(x, y, z);
        let mut b = self.map[bi];
        if b == NONE {
            b = (self.slots.len() / BS) as u32;
            self.map[bi] = b;
            self.slots.resize(self.slots.len() + BS, NONE);
        }
        let s = &mut self.slots[b as usize * BS + Self::local(x, y, z)];
        std::mem::replace(s, v)
    }
}

/// Index of the neighbour offset `(dx, dy, dz) ∈ {-1, 0, 1}³` in a 27-entry
/// stencil (13 = the centre).
#[inline]
pub(crate) const fn offset_index(dx: i32, dy: i32, dz: i32) -> usize {
    ((dx + 1) + 3 * (dy + 1) + 9 * (dz + 1)) as usize
}

/// The offset of stencil entry `o`.
#[inline]
pub(crate) const fn offset_of(o: usize) -> [i32; 3] {
    [
        (o % 3) as i32 - 1,
        ((o / 3) % 3) as i32 - 1,
        (o / 9) as i32 - 1,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sparse_set_get_and_bounds() {
        let mut s = Sparse::new(20);
        assert_eq!(s.get(3, 4, 5), NONE);
        assert_eq!(s.set(3, 4, 5, 7), NONE);
        assert_eq!(s.set(19, 0, 19, 9), NONE);
        assert_eq!(s.get(3, 4, 5), 7);
        assert_eq!(s.get(19, 0, 19), 9);
        assert_eq!(s.get(3, 4, 6), NONE);
        assert_eq!(s.get(-1, 4, 5), NONE);
        assert_eq!(s.get(20, 4, 5), NONE);
        assert_eq!(s.set(3, 4, 5, 8), 7);
        for o in 0..27 {
            let [a, b, c] = offset_of(o);
            assert_eq!(offset_index(a, b, c), o);
        }
        assert_eq!(offset_index(0, 0, 0), 13);
    }
}
