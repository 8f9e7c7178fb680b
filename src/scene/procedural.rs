//! Seeded generator of furnished multi-room apartments.
//!
//! Layout: the footprint `[0, W] × [0, L]` (inside the outer walls) is split
//! recursively (binary space partition) into rooms. Every split becomes an
//! interior wall with one doorway (or a wide opening), which keeps all rooms
//! connected. Outer walls are 0.2 m thick, interior walls 0.1 m, doorways
//! 2.1 m high; floor and ceiling are slabs. Each room gets a type by size
//! (living, kitchen, bedroom, office, bathroom) and furniture built from parts
//! (`furniture.rs`), placed against walls or in the open with clearance in
//! front of doorways, plus clutter on tables, shelves and floors.
//!
//! The same [`ApartmentSpec`] always gives the same mesh.

use glam::{Vec2, Vec3, vec2, vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::furniture::{self, Item};
use super::mesh::{Aabb, TriangleMesh};
use super::solid::{Solid, clearance, mesh_solids};
use crate::error::{Error, Result};

pub const OUTER_WALL_M: f32 = 0.2;
pub const INNER_WALL_M: f32 = 0.1;
pub const DOOR_HEIGHT_M: f32 = 2.1;
/// Smallest room side produced by the partition.
pub const MIN_ROOM_M: f32 = 2.2;

/// What to generate. All lengths in metres.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ApartmentSpec {
    pub seed: u64,
    /// Interior footprint (inside the outer walls), x × y.
    pub size_m: [f32; 2],
    /// Number of rooms aimed for (fewer if the footprint is too small).
    pub rooms: usize,
    pub ceiling_m: f32,
    /// Furniture density in [0, 1].
    pub furniture: f32,
    /// Clutter density in [0, 1].
    pub clutter: f32,
    /// No ceiling slab (and no ceiling fans): rays that pass over the walls
    /// see nothing, like a house mesh scanned without its roof. Large maps
    /// of free space and no-return rays (issue 11's test case).
    #[serde(default)]
    pub open_ceiling: bool,
    /// Footprint centred on the world origin (x and y from -size/2 to
    /// +size/2) instead of starting at it, so map keys cross zero.
    #[serde(default)]
    pub centred: bool,
}

impl ApartmentSpec {
    /// A spec with sizes drawn from `seed` (for training data): 1–6 rooms, 4–14 m sides.
    pub fn random(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5ca9_e000);
        let rooms = rng.random_range(1..=6usize);
        let area = rooms as f32 * rng.random_range(9.0..18.0);
        let aspect = rng.random_range(0.6..1.6f32);
        let w = (area * aspect).sqrt().clamp(3.0, 14.0);
        let l = (area / w).clamp(3.0, 14.0);
        Self {
            seed,
            size_m: [w, l],
            rooms,
            ceiling_m: rng.random_range(2.4..3.0),
            furniture: rng.random_range(0.4..1.0),
            clutter: rng.random_range(0.2..1.0),
            open_ceiling: false,
            centred: false,
        }
    }

    pub fn validate(&self) -> Result<()> {
        let [w, l] = self.size_m;
        if !(w.is_finite()
            && l.is_finite()
            && (2.0..=60.0).contains(&w)
            && (2.0..=60.0).contains(&l))
        {
            return Err(Error::invalid(
                "apartment size",
                format!("{w} x {l} m; each side must be 2..=60 m"),
            ));
        }
        if !(1..=64).contains(&self.rooms) {
            return Err(Error::invalid(
                "apartment rooms",
                format!("{}; expected 1..=64", self.rooms),
            ));
        }
        if !(2.2..=5.0).contains(&self.ceiling_m) {
            return Err(Error::invalid(
                "apartment ceiling",
                format!("{} m; expected 2.2..=5 m", self.ceiling_m),
            ));
        }
        for (name, v) in [("furniture", self.furniture), ("clutter", self.clutter)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::invalid(
                    format!("apartment {name}"),
                    format!("{v}; expected 0..=1"),
                ));
            }
        }
        Ok(())
    }
}

/// The kind of a room, which decides its furniture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum RoomKind {
    Living,
    Kitchen,
    Bedroom,
    Office,
    Bathroom,
    Hall,
}

/// A room: its free interior rectangle (inside the walls).
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Room {
    pub min: Vec2,
    pub max: Vec2,
    pub kind: RoomKind,
}

impl Room {
    pub fn area(&self) -> f32 {
        let e = self.max - self.min;
        e.x * e.y
    }
}

/// A doorway in a wall: the wall runs along `axis` (0 = x, 1 = y) at the
/// other coordinate `at`; the opening spans `from..to` along `axis`.
#[derive(Clone, Copy, Debug)]
struct Door {
    axis: usize,
    at: f32,
    from: f32,
    to: f32,
}

/// A generated apartment.
#[derive(Clone, Debug)]
pub struct Apartment {
    pub spec: ApartmentSpec,
    pub mesh: TriangleMesh,
    /// Every solid part (structure and furniture), for clearance queries.
    pub solids: Vec<Solid>,
    pub rooms: Vec<Room>,
    /// Explorable space: inside the outer walls, floor to ceiling.
    pub interior: Aabb,
}

impl Apartment {
    /// Distance from `p` to the nearest solid, metres.
    pub fn clearance(&self, p: Vec3) -> f32 {
        clearance(&self.solids, p)
    }
}

#[derive(Clone, Copy, Debug)]
struct Rect {
    min: Vec2,
    max: Vec2,
}

impl Rect {
    fn size(&self) -> Vec2 {
        self.max - self.min
    }
    fn area(&self) -> f32 {
        self.size().x * self.size().y
    }
}

/// Generates the apartment for `spec`.
pub fn generate(spec: &ApartmentSpec) -> Result<Apartment> {
    spec.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let [w, l] = spec.size_m;
    let h = spec.ceiling_m;
    let (rects, doors, walls) = partition(
        &mut rng,
        Rect {
            min: Vec2::ZERO,
            max: vec2(w, l),
        },
        spec.rooms,
    );

    let mut solids = Vec::new();
    // Floor, ceiling and outer walls.
    let o = OUTER_WALL_M;
    solids.push(Solid::aabb(vec3(-o, -o, -0.1), vec3(w + o, l + o, 0.0)));
    if !spec.open_ceiling {
        solids.push(Solid::aabb(vec3(-o, -o, h), vec3(w + o, l + o, h + 0.1)));
    }
    solids.push(Solid::aabb(vec3(-o, -o, 0.0), vec3(0.0, l + o, h)));
    solids.push(Solid::aabb(vec3(w, -o, 0.0), vec3(w + o, l + o, h)));
    solids.push(Solid::aabb(vec3(0.0, -o, 0.0), vec3(w, 0.0, h)));
    solids.push(Solid::aabb(vec3(0.0, l, 0.0), vec3(w, l + o, h)));
    // Interior walls with their doorways cut out.
    for wall in &walls {
        wall_solids(wall, &doors, h, &mut solids);
    }

    let mut rooms = assign_kinds(&mut rng, &rects);
    rooms.sort_by(|a, b| (a.min.x, a.min.y).partial_cmp(&(b.min.x, b.min.y)).unwrap());
    for room in &rooms {
        furnish(&mut rng, room, &doors, spec, &mut solids);
    }

    let mut interior = Aabb::new(Vec3::ZERO, vec3(w, l, h));
    if spec.centred {
        let shift = vec3(-0.5 * w, -0.5 * l, 0.0);
        for s in &mut solids {
            *s = s.placed(0.0, shift);
        }
        for r in &mut rooms {
            r.min += shift.truncate();
            r.max += shift.truncate();
        }
        interior = Aabb::new(interior.min + shift, interior.max + shift);
    }
    let mesh = mesh_solids(&solids);
    Ok(Apartment {
        spec: *spec,
        mesh,
        solids,
        rooms,
        interior,
    })
}

/// A full-length interior wall before doorways are cut: runs along `axis` at `at` from `from` to `to`.
#[derive(Clone, Copy, Debug)]
struct Wall {
    axis: usize,
    at: f32,
    from: f32,
    to: f32,
}

fn partition(
    rng: &mut ChaCha8Rng,
    footprint: Rect,
    target: usize,
) -> (Vec<Rect>, Vec<Door>, Vec<Wall>) {
    let mut rects = vec![footprint];
    let mut doors: Vec<Door> = Vec::new();
    let mut walls = Vec::new();
    let mut stuck = vec![false];
    while rects.len() < target {
        // Split the largest rectangle that still can be split.
        let Some(i) = (0..rects.len())
            .filter(|&i| {
                !stuck[i] && rects[i].size().max_element() >= 2.0 * MIN_ROOM_M + INNER_WALL_M
            })
            .max_by(|&a, &b| rects[a].area().partial_cmp(&rects[b].area()).unwrap())
        else {
            break;
        };
        let r = rects[i];
        let s = r.size();
        // Split across the longer side (the new wall runs along the other axis);
        // if doorways on the boundary block every split there, try the other side.
        let preferred = if s.x >= s.y { 0 } else { 1 };
        let mut chosen = None;
        for split_axis in [preferred, 1 - preferred] {
            if s[split_axis] < 2.0 * MIN_ROOM_M + INNER_WALL_M {
                continue;
            }
            let wall_axis = 1 - split_axis;
            let lo = r.min[split_axis] + MIN_ROOM_M;
            let hi = r.max[split_axis] - MIN_ROOM_M;
            for attempt in 0..24 {
                // Prefer splits near the middle; widen to the full range if doorways block them.
                let spread = if attempt < 8 { 0.5 } else { 1.0 };
                let c = lo + (hi - lo) * (0.5 + spread * (rng.random_range(0.0..1.0f32) - 0.5));
                // Do not let the new wall end in an existing doorway of the rectangle's boundary.
                let blocked = doors.iter().any(|d| {
                    d.axis == split_axis
                        && (d.at - r.min[wall_axis])
                            .abs()
                            .min((d.at - r.max[wall_axis]).abs())
                            < 0.01
                        && c > d.from - 0.5
                        && c < d.to + 0.5
                });
                if !blocked {
                    chosen = Some((split_axis, c));
                    break;
                }
            }
            if chosen.is_some() {
                break;
            }
        }
        let Some((split_axis, c)) = chosen else {
            stuck[i] = true;
            continue;
        };
        let wall_axis = 1 - split_axis;
        let (from, to) = (r.min[wall_axis], r.max[wall_axis]);
        let len = to - from;
        let wide = len > 3.2 && rng.random_bool(0.2);
        let dw = if wide {
            rng.random_range(1.6..2.4f32).min(len - 1.0)
        } else {
            rng.random_range(0.8..1.0)
        };
        let margin = 0.35;
        let start = rng.random_range(from + margin..(to - margin - dw).max(from + margin + 1e-3));
        doors.push(Door {
            axis: wall_axis,
            at: c,
            from: start,
            to: start + dw,
        });
        walls.push(Wall {
            axis: wall_axis,
            at: c,
            from,
            to,
        });
        let mut a = r;
        let mut b = r;
        a.max[split_axis] = c;
        b.min[split_axis] = c;
        rects[i] = a;
        rects.push(b);
        stuck[i] = false;
        stuck.push(false);
    }
    // Shrink rooms by half an interior wall wherever they border one.
    let shrunk = rects
        .iter()
        .map(|r| {
            let mut s = *r;
            for k in 0..2 {
                if r.min[k] > footprint.min[k] + 1e-3 {
                    s.min[k] += 0.5 * INNER_WALL_M;
                }
                if r.max[k] < footprint.max[k] - 1e-3 {
                    s.max[k] -= 0.5 * INNER_WALL_M;
                }
            }
            s
        })
        .collect();
    (shrunk, doors, walls)
}

fn wall_solids(wall: &Wall, doors: &[Door], h: f32, out: &mut Vec<Solid>) {
    let t = 0.5 * INNER_WALL_M;
    let make = |a0: f32, a1: f32, z0: f32, z1: f32| {
        let (mut min, mut max) = (Vec3::ZERO, Vec3::ZERO);
        min[wall.axis] = a0;
        max[wall.axis] = a1;
        min[1 - wall.axis] = wall.at - t;
        max[1 - wall.axis] = wall.at + t;
        min.z = z0;
        max.z = z1;
        Solid::aabb(min, max)
    };
    let mut openings: Vec<&Door> = doors
        .iter()
        .filter(|d| {
            d.axis == wall.axis
                && (d.at - wall.at).abs() < 1e-4
                && d.from >= wall.from - 1e-3
                && d.to <= wall.to + 1e-3
        })
        .collect();
    openings.sort_by(|a, b| a.from.partial_cmp(&b.from).unwrap());
    let mut cursor = wall.from;
    for d in openings {
        if d.from > cursor {
            out.push(make(cursor, d.from, 0.0, h));
        }
        out.push(make(d.from, d.to, DOOR_HEIGHT_M.min(h - 0.05), h));
        cursor = d.to;
    }
    if wall.to > cursor {
        out.push(make(cursor, wall.to, 0.0, h));
    }
}

fn assign_kinds(rng: &mut ChaCha8Rng, rects: &[Rect]) -> Vec<Room> {
    let mut order: Vec<usize> = (0..rects.len()).collect();
    order.sort_by(|&a, &b| rects[b].area().partial_cmp(&rects[a].area()).unwrap());
    let mut kinds = vec![RoomKind::Hall; rects.len()];
    for (rank, &i) in order.iter().enumerate() {
        let r = rects[i];
        let narrow = r.size().min_element() < 2.0;
        kinds[i] = match rank {
            _ if narrow => RoomKind::Hall,
            0 => RoomKind::Living,
            1 if rects.len() > 2 => RoomKind::Kitchen,
            _ if r.area() < 9.0 && rank == rects.len() - 1 && rects.len() > 2 => RoomKind::Bathroom,
            _ => {
                if rng.random_bool(0.7) {
                    RoomKind::Bedroom
                } else {
                    RoomKind::Office
                }
            }
        };
    }
    if rects.len() == 2 {
        kinds[order[1]] = RoomKind::Bedroom;
    }
    rects
        .iter()
        .zip(kinds)
        .map(|(r, kind)| Room {
            min: r.min,
            max: r.max,
            kind,
        })
        .collect()
}

/// Footprints placed so far in a room (axis-aligned, world frame) plus keep-out zones.
struct Floorplan {
    taken: Vec<(Vec2, Vec2)>,
    room: Room,
}

impl Floorplan {
    /// True if `min..max` lies inside the room and keeps `margin` from everything taken.
    fn free(&self, min: Vec2, max: Vec2, margin: f32) -> bool {
        let inside = min.cmpge(self.room.min + Vec2::splat(0.02)).all()
            && max.cmple(self.room.max - Vec2::splat(0.02)).all();
        let (min, max) = (min - Vec2::splat(margin), max + Vec2::splat(margin));
        inside
            && self
                .taken
                .iter()
                .all(|(a, b)| max.x <= a.x || min.x >= b.x || max.y <= a.y || min.y >= b.y)
    }
}

/// Yaw for an item whose local +Y (front) should face the unit direction `n`.
fn yaw_facing(n: Vec2) -> f32 {
    n.y.atan2(n.x) - std::f32::consts::FRAC_PI_2
}

/// Axis-aligned footprint of an item placed at `c` with `yaw` (multiple of 90°).
fn footprint(item: &Item, c: Vec2, yaw: f32) -> (Vec2, Vec2) {
    let (s, co) = yaw.sin_cos();
    let e = vec2(
        (co * item.half.x).abs() + (s * item.half.y).abs(),
        (s * item.half.x).abs() + (co * item.half.y).abs(),
    );
    (c - e, c + e)
}

/// Places `item` at `c` with `yaw` if free; adds its parts and clutter. Returns success.
#[allow(clippy::too_many_arguments)]
fn place(
    rng: &mut ChaCha8Rng,
    plan: &mut Floorplan,
    item: &Item,
    c: Vec2,
    yaw: f32,
    clutter: f32,
    margin: f32,
    out: &mut Vec<Solid>,
) -> bool {
    let (min, max) = footprint(item, c, yaw);
    if !plan.free(min, max, margin) {
        return false;
    }
    plan.taken.push((min, max));
    let offset = c.extend(0.0);
    out.extend(item.parts.iter().map(|p| p.placed(yaw, offset)));
    for sup in &item.supports {
        let n = (sup.half.x * sup.half.y * 8.0 * clutter).round() as i32;
        for _ in 0..n.min(6) {
            let local = sup.center
                + vec2(
                    rng.random_range(-1.0..1.0f32),
                    rng.random_range(-1.0..1.0f32),
                ) * sup.half;
            let obj = furniture::clutter_object(rng, local.extend(sup.z), sup.half);
            out.push(obj.placed(yaw, offset));
        }
    }
    true
}

/// Tries to place `item` with its back against one of the room's walls.
fn place_against_wall(
    rng: &mut ChaCha8Rng,
    plan: &mut Floorplan,
    item: &Item,
    clutter: f32,
    out: &mut Vec<Solid>,
) -> bool {
    let r = plan.room;
    for _ in 0..20 {
        let side = rng.random_range(0..4);
        let (n, along_axis) = match side {
            0 => (vec2(0.0, 1.0), 0),  // wall at min.y, facing +y
            1 => (vec2(0.0, -1.0), 0), // wall at max.y
            2 => (vec2(1.0, 0.0), 1),  // wall at min.x
            _ => (vec2(-1.0, 0.0), 1), // wall at max.x
        };
        let yaw = yaw_facing(n);
        let depth = item.half.y + 0.03;
        let lo = r.min[along_axis] + item.half.x + 0.05;
        let hi = r.max[along_axis] - item.half.x - 0.05;
        if hi <= lo {
            continue;
        }
        let t = rng.random_range(lo..hi);
        let mut c = Vec2::ZERO;
        c[along_axis] = t;
        let other = 1 - along_axis;
        c[other] = if n[other] > 0.0 {
            r.min[other] + depth
        } else {
            r.max[other] - depth
        };
        if place(rng, plan, item, c, yaw, clutter, 0.05, out) {
            return true;
        }
    }
    false
}

/// Tries to place `item` in the open part of the room, aligned to the walls.
fn place_in_open(
    rng: &mut ChaCha8Rng,
    plan: &mut Floorplan,
    item: &Item,
    clutter: f32,
    margin: f32,
    out: &mut Vec<Solid>,
) -> Option<(Vec2, f32)> {
    let r = plan.room;
    for _ in 0..20 {
        let yaw = std::f32::consts::FRAC_PI_2 * rng.random_range(0..4) as f32;
        let c = vec2(
            rng.random_range(r.min.x..r.max.x),
            rng.random_range(r.min.y..r.max.y),
        );
        if place(rng, plan, item, c, yaw, clutter, margin, out) {
            return Some((c, yaw));
        }
    }
    None
}

/// Furnishes `room` by its kind. One long function on purpose: it is a
/// sequence of seeded draws from `rng`, and the order of those draws defines
/// every named scene (and the suites' results), so it reads as one recipe
/// per room kind rather than being split where a reordering could slip in.
fn furnish(
    rng: &mut ChaCha8Rng,
    room: &Room,
    doors: &[Door],
    spec: &ApartmentSpec,
    out: &mut Vec<Solid>,
) {
    let mut plan = Floorplan {
        taken: Vec::new(),
        room: *room,
    };
    // Keep doorways passable: 1.1 m deep zones on both sides.
    for d in doors {
        let (mut min, mut max) = (Vec2::ZERO, Vec2::ZERO);
        min[d.axis] = d.from - 0.25;
        max[d.axis] = d.to + 0.25;
        min[1 - d.axis] = d.at - 1.1;
        max[1 - d.axis] = d.at + 1.1;
        plan.taken.push((min, max));
    }
    let f = spec.furniture;
    let c = spec.clutter;
    let extra = |rng: &mut ChaCha8Rng, p: f32| rng.random_bool((p * f).clamp(0.0, 1.0) as f64);
    let size = room.max - room.min;
    match room.kind {
        RoomKind::Living => {
            let sofa = furniture::sofa(rng, if size.max_element() > 4.0 { 3 } else { 2 });
            place_against_wall(rng, &mut plan, &sofa, c, out);
            if extra(rng, 1.0) {
                let t = furniture::table(rng, 1.0, 0.55, 0.42);
                place_in_open(rng, &mut plan, &t, c, 0.35, out);
            }
            if extra(rng, 0.9) {
                let w = rng.random_range(1.2..1.8);
                let h = rng.random_range(0.45..0.6);
                let mut s = furniture::cabinet(rng, w, 0.45, h);
                let z = s.supports[0].z;
                s.parts.extend(furniture::tv(rng, z));
                s.supports.clear();
                place_against_wall(rng, &mut plan, &s, c, out);
            }
            for _ in 0..2 {
                if extra(rng, 0.7) {
                    let shelf = furniture::bookshelf(rng);
                    place_against_wall(rng, &mut plan, &shelf, c, out);
                }
            }
            if extra(rng, 0.6) {
                let a = furniture::sofa(rng, 1);
                place_against_wall(rng, &mut plan, &a, c, out);
            }
            if extra(rng, 0.6) {
                let lamp = furniture::floor_lamp(rng);
                place_in_open(rng, &mut plan, &lamp, c, 0.1, out);
            }
            if extra(rng, 0.6) {
                out.extend(ceiling_fan_at(rng, room, spec));
            }
        }
        RoomKind::Kitchen => {
            let run = (size.max_element() - 1.6).clamp(1.2, 3.5);
            let counter = furniture::kitchen_counter(rng, run);
            place_against_wall(rng, &mut plan, &counter, c, out);
            dining_set(rng, &mut plan, c, out, f);
        }
        RoomKind::Bedroom => {
            let bed = furniture::bed(rng);
            if place_against_wall(rng, &mut plan, &bed, c, out) {
                for _ in 0..2 {
                    if extra(rng, 0.8) {
                        let ns = furniture::cabinet(rng, 0.45, 0.4, 0.55);
                        place_against_wall(rng, &mut plan, &ns, c, out);
                    }
                }
            }
            if extra(rng, 0.9) {
                let w = rng.random_range(0.8..1.8);
                let h = rng.random_range(1.8..2.2);
                let wardrobe = furniture::cabinet(rng, w, 0.6, h);
                place_against_wall(rng, &mut plan, &wardrobe, c, out);
            }
            if extra(rng, 0.4) {
                desk_set(rng, &mut plan, c, out);
            }
            if extra(rng, 0.5) {
                out.extend(ceiling_fan_at(rng, room, spec));
            }
        }
        RoomKind::Office => {
            desk_set(rng, &mut plan, c, out);
            for _ in 0..3 {
                if extra(rng, 0.7) {
                    let shelf = furniture::bookshelf(rng);
                    place_against_wall(rng, &mut plan, &shelf, c, out);
                }
            }
            if extra(rng, 0.5) {
                let w = rng.random_range(0.8..1.2);
                let h = rng.random_range(0.7..1.1);
                let cab = furniture::cabinet(rng, w, 0.5, h);
                place_against_wall(rng, &mut plan, &cab, c, out);
            }
        }
        RoomKind::Bathroom => {
            let tub = furniture::bathtub(rng);
            place_against_wall(rng, &mut plan, &tub, c, out);
            let toilet = furniture::toilet(rng);
            place_against_wall(rng, &mut plan, &toilet, c, out);
            let sink = furniture::cabinet(rng, 0.6, 0.45, 0.85);
            place_against_wall(rng, &mut plan, &sink, c, out);
        }
        RoomKind::Hall => {
            if extra(rng, 0.6) {
                let w = rng.random_range(0.6..1.2);
                let h = rng.random_range(0.8..1.0);
                let cab = furniture::cabinet(rng, w, 0.35, h);
                place_against_wall(rng, &mut plan, &cab, c, out);
            }
        }
    }
    // Plants and floor clutter near walls.
    for _ in 0..(room.area() * 0.15 * f) as i32 {
        let p = furniture::plant(rng);
        place_against_wall(rng, &mut plan, &p, c, out);
    }
    for _ in 0..(room.area() * 0.3 * c) as i32 {
        let half = vec2(rng.random_range(0.1..0.25), rng.random_range(0.1..0.25));
        let item = Item {
            parts: vec![Solid::aabb(
                (-half).extend(0.0),
                half.extend(rng.random_range(0.1..0.45)),
            )],
            half,
            supports: vec![],
        };
        if rng.random_bool(0.5) {
            place_against_wall(rng, &mut plan, &item, 0.0, out);
        } else {
            place_in_open(rng, &mut plan, &item, 0.0, 0.3, out);
        }
    }
}

/// A fan hanging from the ceiling at the room's centre; none under an open
/// ceiling (still drawn, so the seeded draws that follow stay the same).
fn ceiling_fan_at(rng: &mut ChaCha8Rng, room: &Room, spec: &ApartmentSpec) -> Vec<Solid> {
    let c = 0.5 * (room.min + room.max);
    let fan = furniture::ceiling_fan(rng, spec.ceiling_m);
    if spec.open_ceiling {
        return Vec::new();
    }
    fan.into_iter()
        .map(|s| s.placed(0.0, c.extend(0.0)))
        .collect()
}

/// A table with chairs around it, placed as one item so the chairs get room too.
fn dining_set(
    rng: &mut ChaCha8Rng,
    plan: &mut Floorplan,
    clutter: f32,
    out: &mut Vec<Solid>,
    f: f32,
) {
    let (w, d) = (rng.random_range(1.0..1.8), rng.random_range(0.75..0.95));
    let mut set = furniture::table(rng, w, d, 0.75);
    let per_side = if w > 1.4 { 2 } else { 1 };
    for side in [-1.0f32, 1.0] {
        for k in 0..per_side {
            if !rng.random_bool((0.5 + 0.5 * f) as f64) {
                continue;
            }
            let x = (k as f32 + 0.5) / per_side as f32 * w - 0.5 * w;
            let chair = furniture::chair(rng);
            // Chair fronts face the table.
            let yaw = if side > 0.0 {
                std::f32::consts::PI
            } else {
                0.0
            };
            let at = vec3(x, side * (0.5 * d + 0.15), 0.0);
            set.parts
                .extend(chair.parts.iter().map(|s| s.placed(yaw, at)));
        }
    }
    set.half += Vec2::splat(0.45);
    place_in_open(rng, plan, &set, clutter, 0.3, out);
}

/// A desk against a wall with a chair in front of it, placed as one item.
fn desk_set(rng: &mut ChaCha8Rng, plan: &mut Floorplan, clutter: f32, out: &mut Vec<Solid>) {
    let w = rng.random_range(1.0..1.5);
    let d = rng.random_range(0.55..0.7);
    let desk = furniture::table(rng, w, d, 0.74);
    let chair = furniture::chair(rng);
    let reach = 0.65;
    let shift = vec3(0.0, -0.5 * reach, 0.0);
    let mut set = Item {
        parts: desk.parts.iter().map(|s| s.placed(0.0, shift)).collect(),
        half: desk.half + vec2(0.0, 0.5 * reach),
        supports: desk
            .supports
            .iter()
            .map(|s| furniture::Support {
                center: s.center + shift.truncate(),
                ..*s
            })
            .collect(),
    };
    let chair_at = vec3(0.0, desk.half.y + 0.2, 0.0) + shift;
    set.parts.extend(
        chair
            .parts
            .iter()
            .map(|s| s.placed(std::f32::consts::PI, chair_at)),
    );
    place_against_wall(rng, plan, &set, clutter, out);
}

/// Up to `n` start positions in free space: at `height_m`, at least
/// `min_clearance_m` from every solid, spread over different rooms (largest
/// first), each with a seeded yaw. Deterministic for a given apartment and seed.
pub fn start_poses(
    apartment: &Apartment,
    n: usize,
    height_m: f32,
    min_clearance_m: f32,
    seed: u64,
) -> Vec<(Vec3, f32)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x57a2_7000);
    let mut order: Vec<usize> = (0..apartment.rooms.len()).collect();
    order.sort_by(|&a, &b| {
        apartment.rooms[b]
            .area()
            .partial_cmp(&apartment.rooms[a].area())
            .unwrap()
    });
    let mut out: Vec<(Vec3, f32)> = Vec::new();
    let mut round = 0;
    while out.len() < n && round < 4 {
        for &ri in &order {
            if out.len() >= n {
                break;
            }
            let r = apartment.rooms[ri];
            for _ in 0..200 {
                let p = vec3(
                    rng.random_range(r.min.x..r.max.x),
                    rng.random_range(r.min.y..r.max.y),
                    height_m,
                );
                let spread = out.iter().all(|(q, _)| q.distance(p) > 1.0);
                if spread && apartment.clearance(p) >= min_clearance_m {
                    out.push((
                        p,
                        rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
                    ));
                    break;
                }
            }
        }
        round += 1;
    }
    out
}
