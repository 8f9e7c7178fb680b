//! Space-filling-curve serialization of integer grid coordinates (Point
//! Transformer V3): z-order (Morton) and Hilbert codes, each also with x and y
//! transposed, so attention patches along different curves see different
//! neighbourhoods. Coordinates are non-negative, up to [`BITS`] bits per axis.

use glam::UVec3;

/// Bits per axis of a code (codes use 3 × BITS bits).
pub const BITS: u32 = 16;

/// A serialization order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Order {
    Z,
    ZTrans,
    Hilbert,
    HilbertTrans,
}

impl Order {
    pub const ALL: [Order; 4] = [Order::Z, Order::ZTrans, Order::Hilbert, Order::HilbertTrans];

    /// The curve code of `c` under this order.
    pub fn code(self, c: UVec3) -> u64 {
        match self {
            Order::Z => z_order(c),
            Order::ZTrans => z_order(UVec3::new(c.y, c.x, c.z)),
            Order::Hilbert => hilbert(c, BITS),
            Order::HilbertTrans => hilbert(UVec3::new(c.y, c.x, c.z), BITS),
        }
    }
}

/// Spreads the low 16 bits of `v` so bit i lands at bit 3i.
fn spread3(v: u32) -> u64 {
    let mut x = (v & 0xffff) as u64;
    x = (x | (x << 32)) & 0x001f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x001f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// Morton code: bit i of x, y, z at bits 3i, 3i+1, 3i+2.
pub fn z_order(c: UVec3) -> u64 {
    spread3(c.x) | (spread3(c.y) << 1) | (spread3(c.z) << 2)
}

/// Hilbert index of `c` on a 2^bits grid (Skilling's transpose algorithm,
/// "Programming the Hilbert curve", 2004): consecutive indices are
/// face-adjacent cells.
pub fn hilbert(c: UVec3, bits: u32) -> u64 {
    let mut x = [c.x, c.y, c.z];
    let m = 1u32 << (bits - 1);
    // Inverse undo of excess work.
    let mut q = m;
    while q > 1 {
        let p = q - 1;
        for i in 0..3 {
            if x[i] & q != 0 {
                x[0] ^= p;
            } else {
                let t = (x[0] ^ x[i]) & p;
                x[0] ^= t;
                x[i] ^= t;
            }
        }
        q >>= 1;
    }
    // Gray encode.
    for i in 1..3 {
        x[i] ^= x[i - 1];
    }
    let mut t = 0;
    let mut q = m;
    while q > 1 {
        if x[2] & q != 0 {
            t ^= q - 1;
        }
        q >>= 1;
    }
    for v in &mut x {
        *v ^= t;
    }
    // Interleave the transposed form, most significant bit first (x[0] highest).
    let mut h = 0u64;
    for b in (0..bits).rev() {
        for v in &x {
            h = (h << 1) | ((v >> b) & 1) as u64;
        }
    }
    h
}

/// Indices of `codes` in ascending code order (stable: ties keep input order).
pub fn argsort(codes: &[u64]) -> Vec<u32> {
    let mut idx: Vec<u32> = (0..codes.len() as u32).collect();
    idx.sort_by_key(|&i| codes[i as usize]);
    idx
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct reference: interleave bit by bit.
    fn z_ref(c: UVec3) -> u64 {
        let mut code = 0u64;
        for i in 0..BITS {
            code |= (((c.x >> i) & 1) as u64) << (3 * i);
            code |= (((c.y >> i) & 1) as u64) << (3 * i + 1);
            code |= (((c.z >> i) & 1) as u64) << (3 * i + 2);
        }
        code
    }

    #[test]
    fn z_order_matches_bitwise_reference() {
        let mut s = 7u64;
        for _ in 0..2000 {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            let c = UVec3::new(
                (s >> 16) as u32 & 0xffff,
                (s >> 32) as u32 & 0xffff,
                (s >> 48) as u32 & 0xffff,
            );
            assert_eq!(z_order(c), z_ref(c));
        }
    }

    #[test]
    fn hilbert_is_a_bijection_with_adjacent_steps() {
        let bits = 3;
        let n = 1u32 << bits;
        let mut by_code = vec![None; (n * n * n) as usize];
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let h = hilbert(UVec3::new(x, y, z), bits) as usize;
                    assert!(by_code[h].is_none(), "code {h} used twice");
                    by_code[h] = Some(UVec3::new(x, y, z));
                }
            }
        }
        for w in by_code.windows(2) {
            let (a, b) = (w[0].unwrap().as_ivec3(), w[1].unwrap().as_ivec3());
            assert_eq!(
                (a - b).abs().element_sum(),
                1,
                "{a} → {b} is not a unit step"
            );
        }
        assert_eq!(by_code[0], Some(UVec3::ZERO));
    }

    #[test]
    fn transposed_orders_swap_x_and_y() {
        let c = UVec3::new(5, 9, 2);
        assert_eq!(Order::ZTrans.code(c), Order::Z.code(UVec3::new(9, 5, 2)));
        assert_eq!(
            Order::HilbertTrans.code(c),
            Order::Hilbert.code(UVec3::new(9, 5, 2))
        );
        // Parents of z-order children share the code prefix: children of a cell are contiguous.
        let parent = z_order(c / 2);
        for d in 0..8u32 {
            let child = c / 2 * 2 + UVec3::new(d & 1, (d >> 1) & 1, d >> 2);
            assert_eq!(z_order(child) >> 3, parent);
        }
    }
}
