//! Furniture built from parts, in an item-local frame: origin at the centre
//! of the footprint on the floor, +Z up, the item's front facing +Y, metres.
//! Sizes are drawn from realistic ranges with the caller's seeded RNG.

use glam::{Vec2, Vec3, vec3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::solid::Solid;

/// A flat top where clutter can stand: centre (local frame), half-extents, height.
#[derive(Clone, Copy, Debug)]
pub struct Support {
    pub center: Vec2,
    pub half: Vec2,
    pub z: f32,
}

/// One piece of furniture in its local frame.
#[derive(Clone, Debug, Default)]
pub struct Item {
    pub parts: Vec<Solid>,
    /// Footprint half-extents (x = width, y = depth).
    pub half: Vec2,
    pub supports: Vec<Support>,
}

fn bx(min: Vec3, max: Vec3) -> Solid {
    Solid::aabb(min, max)
}

/// Four square legs of side `s` under a `w × d` top, from the floor to `h`.
fn legs(parts: &mut Vec<Solid>, w: f32, d: f32, s: f32, h: f32) {
    for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        let c = vec3(sx * (0.5 * w - s), sy * (0.5 * d - s), 0.0);
        parts.push(bx(
            c - vec3(0.5 * s, 0.5 * s, 0.0),
            c + vec3(0.5 * s, 0.5 * s, h),
        ));
    }
}

pub fn bed(rng: &mut ChaCha8Rng) -> Item {
    let w = if rng.random_bool(0.5) {
        rng.random_range(0.9..1.1)
    } else {
        rng.random_range(1.4..1.8)
    };
    let l = rng.random_range(1.95..2.1);
    let (hw, hl) = (0.5 * w, 0.5 * l);
    let mut parts = Vec::new();
    legs(&mut parts, w, l, 0.07, 0.12);
    parts.push(bx(vec3(-hw, -hl, 0.12), vec3(hw, hl, 0.3)));
    parts.push(bx(
        vec3(-hw + 0.03, -hl + 0.03, 0.3),
        vec3(hw - 0.03, hl - 0.03, 0.52),
    ));
    // Headboard at the back (against the wall).
    parts.push(bx(
        vec3(-hw, -hl - 0.06, 0.0),
        vec3(hw, -hl, rng.random_range(0.9..1.2)),
    ));
    let pillows = if w > 1.3 { 2 } else { 1 };
    for k in 0..pillows {
        let pw = (w - 0.2) / pillows as f32 - 0.05;
        let x0 = -hw + 0.1 + k as f32 * (pw + 0.05);
        parts.push(bx(
            vec3(x0, -hl + 0.08, 0.52),
            vec3(x0 + pw, -hl + 0.45, 0.64),
        ));
    }
    if rng.random_bool(0.4) {
        parts.push(bx(vec3(-hw, hl, 0.0), vec3(hw, hl + 0.05, 0.55)));
    }
    Item {
        parts,
        half: Vec2::new(hw, hl + 0.06),
        supports: vec![],
    }
}

/// A closed box-like unit (nightstand, cabinet, wardrobe, sideboard) with handles on the front.
pub fn cabinet(rng: &mut ChaCha8Rng, w: f32, d: f32, h: f32) -> Item {
    let (hw, hd) = (0.5 * w, 0.5 * d);
    let mut parts = vec![bx(vec3(-hw, -hd, 0.0), vec3(hw, hd, h))];
    let doors = ((w / 0.5).round() as i32).max(1);
    let handle_z = if h > 1.2 {
        rng.random_range(0.9..1.1)
    } else {
        h - 0.08
    };
    for k in 0..doors {
        let x = -hw + (k as f32 + 0.5) * w / doors as f32;
        parts.push(bx(
            vec3(x - 0.06, hd, handle_z - 0.015),
            vec3(x + 0.06, hd + 0.03, handle_z + 0.015),
        ));
    }
    let supports = vec![Support {
        center: Vec2::ZERO,
        half: Vec2::new(hw - 0.05, hd - 0.05),
        z: h,
    }];
    Item {
        parts,
        half: Vec2::new(hw, hd + 0.03),
        supports,
    }
}

pub fn bookshelf(rng: &mut ChaCha8Rng) -> Item {
    let w = rng.random_range(0.7..1.4);
    let d: f32 = 0.32;
    let h = rng.random_range(1.5..2.1);
    let (hw, hd) = (0.5 * w, 0.5 * d);
    let t = 0.02;
    let mut parts = vec![
        bx(vec3(-hw, -hd, 0.0), vec3(-hw + t, hd, h)),
        bx(vec3(hw - t, -hd, 0.0), vec3(hw, hd, h)),
        bx(vec3(-hw, -hd, 0.0), vec3(hw, -hd + t, h)),
    ];
    let shelves = ((h - 0.1) / 0.36).floor() as i32;
    let mut supports = Vec::new();
    for k in 0..=shelves {
        let z = 0.05 + k as f32 * (h - 0.1) / shelves as f32;
        parts.push(bx(vec3(-hw + t, -hd + t, z - t), vec3(hw - t, hd, z)));
        if z < h - 0.2 {
            supports.push(Support {
                center: Vec2::new(0.0, 0.01),
                half: Vec2::new(hw - 0.04, hd - 0.05),
                z,
            });
        }
    }
    parts.push(bx(vec3(-hw, -hd, h - t), vec3(hw, hd, h)));
    Item {
        parts,
        half: Vec2::new(hw, hd),
        supports,
    }
}

pub fn table(rng: &mut ChaCha8Rng, w: f32, d: f32, h: f32) -> Item {
    let (hw, hd) = (0.5 * w, 0.5 * d);
    let mut parts = vec![bx(vec3(-hw, -hd, h - 0.04), vec3(hw, hd, h))];
    if rng.random_bool(0.25) && w < 1.3 {
        parts.push(Solid::Cylinder {
            base: Vec3::ZERO,
            radius: 0.05,
            height: h - 0.04,
        });
        parts.push(Solid::Cylinder {
            base: Vec3::ZERO,
            radius: 0.25,
            height: 0.03,
        });
    } else {
        legs(&mut parts, w, d, 0.05, h - 0.04);
    }
    let supports = vec![Support {
        center: Vec2::ZERO,
        half: Vec2::new(hw - 0.08, hd - 0.08),
        z: h,
    }];
    Item {
        parts,
        half: Vec2::new(hw, hd),
        supports,
    }
}

pub fn chair(rng: &mut ChaCha8Rng) -> Item {
    let w = rng.random_range(0.4..0.5);
    let seat_h = rng.random_range(0.43..0.48);
    let (hw, hd) = (0.5 * w, 0.5 * w);
    let mut parts = Vec::new();
    legs(&mut parts, w, w, 0.035, seat_h - 0.04);
    parts.push(bx(vec3(-hw, -hd, seat_h - 0.04), vec3(hw, hd, seat_h)));
    let back_h = rng.random_range(0.85..1.0);
    if rng.random_bool(0.5) {
        parts.push(bx(vec3(-hw, -hd, seat_h), vec3(hw, -hd + 0.04, back_h)));
    } else {
        // Two posts and a top rail.
        for x0 in [-hw, hw - 0.04] {
            parts.push(bx(
                vec3(x0, -hd, seat_h),
                vec3(x0 + 0.04, -hd + 0.04, back_h),
            ));
        }
        parts.push(bx(
            vec3(-hw, -hd, back_h - 0.12),
            vec3(hw, -hd + 0.04, back_h),
        ));
    }
    Item {
        parts,
        half: Vec2::new(hw, hd),
        supports: vec![],
    }
}

pub fn sofa(rng: &mut ChaCha8Rng, seats: u32) -> Item {
    let seat_w = rng.random_range(0.55..0.7);
    let arm = 0.16;
    let w = seats as f32 * seat_w + 2.0 * arm;
    let d = rng.random_range(0.85..0.95);
    let (hw, hd) = (0.5 * w, 0.5 * d);
    let mut parts = Vec::new();
    legs(&mut parts, w, d, 0.05, 0.08);
    parts.push(bx(vec3(-hw, -hd, 0.08), vec3(hw, hd, 0.3)));
    parts.push(bx(
        vec3(-hw, -hd, 0.3),
        vec3(hw, -hd + 0.2, rng.random_range(0.75..0.9)),
    ));
    for sx in [-1.0f32, 1.0] {
        let x0 = if sx < 0.0 { -hw } else { hw - arm };
        parts.push(bx(vec3(x0, -hd, 0.3), vec3(x0 + arm, hd, 0.6)));
    }
    for k in 0..seats {
        let x0 = -hw + arm + k as f32 * seat_w + 0.01;
        parts.push(bx(
            vec3(x0, -hd + 0.2, 0.3),
            vec3(x0 + seat_w - 0.02, hd - 0.02, 0.44),
        ));
    }
    Item {
        parts,
        half: Vec2::new(hw, hd),
        supports: vec![],
    }
}

pub fn ceiling_fan(rng: &mut ChaCha8Rng, ceiling_z: f32) -> Vec<Solid> {
    let drop = rng.random_range(0.2..0.4);
    let hub_z = ceiling_z - drop - 0.12;
    let mut parts = vec![
        Solid::Cylinder {
            base: vec3(0.0, 0.0, hub_z + 0.12),
            radius: 0.02,
            height: drop,
        },
        Solid::Cylinder {
            base: vec3(0.0, 0.0, hub_z),
            radius: 0.11,
            height: 0.12,
        },
    ];
    let blades = if rng.random_bool(0.5) { 4 } else { 5 };
    let len = rng.random_range(0.45..0.65);
    let offset = rng.random_range(0.0..1.0f32);
    for k in 0..blades {
        let yaw = std::f32::consts::TAU * (k as f32 + offset) / blades as f32;
        let blade = Solid::Box {
            center: vec3(0.1 + 0.5 * len, 0.0, hub_z + 0.04),
            half: vec3(0.5 * len, 0.065, 0.006),
            yaw_rad: 0.0,
        };
        parts.push(blade.placed(yaw, Vec3::ZERO));
    }
    parts
}

pub fn floor_lamp(rng: &mut ChaCha8Rng) -> Item {
    let h = rng.random_range(1.4..1.7);
    let parts = vec![
        Solid::Cylinder {
            base: Vec3::ZERO,
            radius: 0.15,
            height: 0.03,
        },
        Solid::Cylinder {
            base: vec3(0.0, 0.0, 0.03),
            radius: 0.015,
            height: h - 0.25,
        },
        Solid::Cylinder {
            base: vec3(0.0, 0.0, h - 0.25),
            radius: 0.2,
            height: 0.25,
        },
    ];
    Item {
        parts,
        half: Vec2::splat(0.2),
        supports: vec![],
    }
}

pub fn plant(rng: &mut ChaCha8Rng) -> Item {
    let r = rng.random_range(0.12..0.2);
    let h = rng.random_range(0.25..0.4);
    let fh = rng.random_range(0.4..0.9);
    let parts = vec![
        Solid::Cylinder {
            base: Vec3::ZERO,
            radius: r,
            height: h,
        },
        Solid::Box {
            center: vec3(0.0, 0.0, h + 0.5 * fh),
            half: vec3(1.4 * r, 1.4 * r, 0.5 * fh),
            yaw_rad: 0.6,
        },
        Solid::Box {
            center: vec3(0.0, 0.0, h + 0.4 * fh),
            half: vec3(1.2 * r, 1.2 * r, 0.35 * fh),
            yaw_rad: 0.0,
        },
    ];
    Item {
        parts,
        half: Vec2::splat(1.9 * r),
        supports: vec![],
    }
}

/// Kitchen run: base cabinets with a counter, optional wall cabinets above, optional fridge at one end.
pub fn kitchen_counter(rng: &mut ChaCha8Rng, w: f32) -> Item {
    let (hw, d) = (0.5 * w, 0.62);
    let hd = 0.5 * d;
    let mut parts = vec![
        bx(vec3(-hw, -hd, 0.1), vec3(hw, hd - 0.02, 0.88)),
        bx(vec3(-hw, -hd, 0.0), vec3(hw, hd - 0.06, 0.1)),
        bx(vec3(-hw, -hd, 0.88), vec3(hw, hd + 0.02, 0.92)),
    ];
    if rng.random_bool(0.7) {
        parts.push(bx(vec3(-hw, -hd, 1.45), vec3(hw, -hd + 0.35, 2.15)));
    }
    let supports = vec![Support {
        center: Vec2::ZERO,
        half: Vec2::new(hw - 0.1, hd - 0.1),
        z: 0.92,
    }];
    if rng.random_bool(0.6) {
        // A fridge at the right end; recentre so the footprint stays centred.
        parts.push(bx(vec3(hw, -hd, 0.0), vec3(hw + 0.7, hd, 1.8)));
        parts.push(bx(vec3(hw + 0.6, hd, 0.9), vec3(hw + 0.63, hd + 0.04, 1.3)));
        let item = Item {
            parts,
            half: Vec2::new(hw + 0.35, hd + 0.04),
            supports,
        };
        return item.recentered(Vec2::new(0.35, 0.0));
    }
    Item {
        parts,
        half: Vec2::new(hw, hd + 0.02),
        supports,
    }
}

pub fn bathtub(rng: &mut ChaCha8Rng) -> Item {
    let (w, d, h) = (
        rng.random_range(1.5..1.75),
        rng.random_range(0.7..0.8),
        0.55,
    );
    let (hw, hd, t) = (0.5 * w, 0.5 * d, 0.07);
    let parts = vec![
        bx(vec3(-hw, -hd, 0.0), vec3(hw, hd, 0.1)),
        bx(vec3(-hw, -hd, 0.1), vec3(-hw + t, hd, h)),
        bx(vec3(hw - t, -hd, 0.1), vec3(hw, hd, h)),
        bx(vec3(-hw + t, -hd, 0.1), vec3(hw - t, -hd + t, h)),
        bx(vec3(-hw + t, hd - t, 0.1), vec3(hw - t, hd, h)),
    ];
    Item {
        parts,
        half: Vec2::new(hw, hd),
        supports: vec![],
    }
}

pub fn toilet(_rng: &mut ChaCha8Rng) -> Item {
    let parts = vec![
        bx(vec3(-0.19, -0.35, 0.0), vec3(0.19, -0.17, 0.8)),
        Solid::Cylinder {
            base: vec3(0.0, 0.05, 0.0),
            radius: 0.16,
            height: 0.4,
        },
        bx(vec3(-0.12, -0.17, 0.0), vec3(0.12, 0.0, 0.38)),
    ];
    Item {
        parts,
        half: Vec2::new(0.2, 0.35),
        supports: vec![],
    }
}

/// A TV on a stand, for placing on a sideboard top at height `z`.
pub fn tv(rng: &mut ChaCha8Rng, z: f32) -> Vec<Solid> {
    let w = rng.random_range(0.8..1.3);
    let h = 0.56 * w;
    vec![
        bx(vec3(-0.15, -0.1, z), vec3(0.15, 0.1, z + 0.02)),
        bx(vec3(-0.03, -0.03, z + 0.02), vec3(0.03, 0.0, z + 0.12)),
        bx(
            vec3(-0.5 * w, -0.04, z + 0.1),
            vec3(0.5 * w, 0.0, z + 0.1 + h),
        ),
    ]
}

/// One small object (book, box, cup, bottle, vase) standing at `p`.
pub fn clutter_object(rng: &mut ChaCha8Rng, p: Vec3, max_half: Vec2) -> Solid {
    let lim = max_half.min_element().max(0.03);
    if rng.random_bool(0.5) {
        let half = vec3(
            rng.random_range(0.03..0.15f32).min(lim),
            rng.random_range(0.03..0.12f32).min(lim),
            rng.random_range(0.02..0.14),
        );
        Solid::Box {
            center: p + Vec3::Z * half.z,
            half,
            yaw_rad: rng.random_range(-0.6..0.6),
        }
    } else {
        Solid::Cylinder {
            base: p,
            radius: rng.random_range(0.03..0.08f32).min(lim),
            height: rng.random_range(0.08..0.3),
        }
    }
}

impl Item {
    /// Shifts all parts and supports by `-shift` so the footprint is centred again.
    fn recentered(mut self, shift: Vec2) -> Item {
        let s = shift.extend(0.0);
        for p in &mut self.parts {
            *p = p.placed(0.0, -s);
        }
        for sup in &mut self.supports {
            sup.center -= shift;
        }
        self
    }
}
