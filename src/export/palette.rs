//! A fixed 256-colour palette and a constant-time quantiser for animated
//! GIF frames (`episode.gif`).
//!
//! Why: the GIF encoder's own quantiser (NeuQuant, a per-frame neural
//! palette) cost about 20 ms a frame on 2 CPU cores, about 2 s of the main
//! command's 27 s (`perf`, docs/performance.md). The top-down frames are
//! mostly a handful of flat colours (the map's three states, the overlay,
//! the white legend strip), so a fixed palette that holds those colours
//! exactly, plus a grey ramp and a 6 × 6 × 6 colour cube for the rest
//! (the trajectory's colour ramp, anti-aliased text and lines), looks the
//! same and needs one table lookup per pixel.

/// Bits per channel of the lookup table's index (32³ cells).
const LUT_BITS: u32 = 5;
/// Grey levels of the ramp, 0..=255 evenly.
const GREYS: usize = 16;
/// Levels per channel of the colour cube, 0..=255 evenly.
const CUBE: usize = 6;

/// A palette of at most 256 RGB colours and the nearest entry of every
/// 5-bit-per-channel RGB cell.
#[derive(Clone, Debug)]
pub struct Palette {
    /// `[r, g, b, r, g, b, …]`, at most 256 entries.
    rgb: Vec<u8>,
    /// Palette index of each cell, indexed by [`cell`].
    lut: Vec<u8>,
}

/// The lookup cell of an RGB colour.
fn cell(r: u8, g: u8, b: u8) -> usize {
    let s = 8 - LUT_BITS;
    ((r as usize >> s) << (2 * LUT_BITS)) | ((g as usize >> s) << LUT_BITS) | (b as usize >> s)
}

impl Palette {
    /// `exact` first (each maps to itself: the cell of an exact colour
    /// returns it), then a grey ramp and a colour cube, duplicates dropped.
    /// Panics if `exact` holds more than 256 − 232 colours or two exact
    /// colours share a lookup cell (a programming error, caught by the tests).
    pub fn new(exact: &[[u8; 3]]) -> Self {
        let mut colours: Vec<[u8; 3]> = Vec::with_capacity(256);
        let mut push = |c: [u8; 3]| {
            if !colours.contains(&c) {
                colours.push(c);
            }
        };
        exact.iter().copied().for_each(&mut push);
        for i in 0..GREYS {
            let v = (i * 255 / (GREYS - 1)) as u8;
            push([v, v, v]);
        }
        let level = |i: usize| (i * 255 / (CUBE - 1)) as u8;
        for r in 0..CUBE {
            for g in 0..CUBE {
                for b in 0..CUBE {
                    push([level(r), level(g), level(b)]);
                }
            }
        }
        assert!(colours.len() <= 256, "{} palette colours", colours.len());
        // The centre colour of each lookup cell, and its nearest entry.
        let centres =
            (0..1u32 << LUT_BITS).map(|i| ((i << (8 - LUT_BITS)) + (1 << (7 - LUT_BITS))) as u8);
        let mut lut = vec![0u8; 1 << (3 * LUT_BITS)];
        for r in centres.clone() {
            for g in centres.clone() {
                for b in centres.clone() {
                    let nearest = colours
                        .iter()
                        .enumerate()
                        .min_by_key(|(_, c)| {
                            let d = [
                                c[0] as i32 - r as i32,
                                c[1] as i32 - g as i32,
                                c[2] as i32 - b as i32,
                            ];
                            d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                        })
                        .map(|(i, _)| i)
                        .expect("non-empty palette");
                    lut[cell(r, g, b)] = nearest as u8;
                }
            }
        }
        let mut owner = std::collections::HashMap::new();
        for (i, c) in exact.iter().enumerate() {
            let k = cell(c[0], c[1], c[2]);
            if let Some(j) = owner.insert(k, i) {
                assert!(
                    exact[j] == *c,
                    "exact colours {:?} and {c:?} share a lookup cell",
                    exact[j]
                );
            }
            let index = colours.iter().position(|p| p == c).expect("pushed first");
            lut[k] = index as u8;
        }
        Self {
            rgb: colours.concat(),
            lut,
        }
    }

    /// `[r, g, b, …]` of the palette, as a GIF colour table wants it.
    pub fn rgb(&self) -> &[u8] {
        &self.rgb
    }

    /// The palette colour `index` stands for.
    pub fn colour(&self, index: u8) -> [u8; 3] {
        let i = 3 * index as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The palette index of each pixel of `rgb` (`[r, g, b, …]`).
    pub fn quantise(&self, rgb: &[u8]) -> Vec<u8> {
        rgb.chunks_exact(3)
            .map(|p| self.lut[cell(p[0], p[1], p[2])])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXACT: [[u8; 3]; 4] = [
        [20, 20, 20],
        [245, 245, 245],
        [150, 150, 150],
        [220, 0, 160],
    ];

    #[test]
    fn exact_colours_map_to_themselves() {
        let p = Palette::new(&EXACT);
        let px: Vec<u8> = EXACT.concat();
        for (c, i) in EXACT.iter().zip(p.quantise(&px)) {
            assert_eq!(p.colour(i), *c);
        }
        assert!(p.rgb().len() <= 3 * 256 && p.rgb().len().is_multiple_of(3));
    }

    #[test]
    fn every_colour_lands_on_a_near_palette_entry() {
        let p = Palette::new(&EXACT);
        // Every colour on a 5-step grid: its cell's centre is at most half
        // a cell (4) per channel away, and the cube entry nearest that centre
        // at most half a cube step (25.5) per channel, so the palette entry
        // is within √3 · 29.5 in RGB distance.
        let mut worst = 0f32;
        for r in (0..=255).step_by(5) {
            for g in (0..=255).step_by(5) {
                for b in (0..=255).step_by(5) {
                    let i = p.quantise(&[r as u8, g as u8, b as u8])[0];
                    let c = p.colour(i);
                    let d = [
                        c[0] as f32 - r as f32,
                        c[1] as f32 - g as f32,
                        c[2] as f32 - b as f32,
                    ];
                    worst = worst.max((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
                }
            }
        }
        assert!(worst <= 3f32.sqrt() * 29.5, "worst RGB distance {worst}");
        // A grey stays grey.
        let c = p.colour(p.quantise(&[100, 100, 100])[0]);
        assert!(c[0] == c[1] && c[1] == c[2], "{c:?}");
    }

    #[test]
    #[should_panic(expected = "share a lookup cell")]
    fn exact_colours_in_one_cell_are_refused() {
        Palette::new(&[[20, 20, 20], [21, 20, 20]]);
    }
}
