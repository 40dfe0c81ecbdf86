//! A room with a table and several textured objects: per-scene style, per-recording object layout.

use rand::Rng;

use super::geometry::{Vec3, v3};
use super::shapes::Shape;
use super::texture::{Rgb, Texture, random_colour};

/// A solid with its surface texture.
#[derive(Debug, Clone)]
pub struct Solid {
    pub shape: Shape,
    pub texture: Texture,
    /// Strength of the specular highlight.
    pub gloss: f32,
}

/// The look of a scene shared by all its recordings: room, floor, table surface.
#[derive(Debug, Clone)]
pub struct SceneStyle {
    pub wall: Texture,
    pub floor: Texture,
    pub ceiling: Rgb,
    pub table: Texture,
    pub table_height: f64,
}

impl SceneStyle {
    /// A random style.
    pub fn random(rng: &mut impl Rng) -> SceneStyle {
        let wall_a = random_colour(rng, 0.7, 0.9).map(|c| 0.55 + 0.45 * c);
        let wall_b = wall_a.map(|c| c * 0.85);
        let floor = if rng.random_bool(0.5) {
            let a = random_colour(rng, 0.5, 0.8).map(|c| 0.4 + 0.5 * c);
            Texture::Checker {
                a,
                b: a.map(|c| c * 0.7),
                size: rng.random_range(0.2..0.4),
            }
        } else {
            Texture::Wood {
                a: [0.45, 0.3, 0.18],
                b: [0.3, 0.19, 0.1],
                scale: 0.05,
                seed: rng.random(),
            }
        };
        let table = match rng.random_range(0..3) {
            0 => Texture::Wood {
                a: [0.62, 0.45, 0.28],
                b: [0.48, 0.32, 0.18],
                scale: rng.random_range(0.02..0.05),
                seed: rng.random(),
            },
            1 => {
                let a = random_colour(rng, 0.75, 0.95).map(|c| 0.7 + 0.3 * c);
                Texture::Noise {
                    a,
                    b: a.map(|c| c * 0.88),
                    scale: 0.03,
                    seed: rng.random(),
                }
            }
            _ => Texture::Noise {
                a: [0.5, 0.5, 0.52],
                b: [0.36, 0.36, 0.4],
                scale: 0.01,
                seed: rng.random(),
            },
        };
        SceneStyle {
            wall: Texture::Stripes {
                a: wall_a,
                b: wall_b,
                width: rng.random_range(0.08..0.3),
                slant: 0.0,
            },
            floor,
            ceiling: [0.9, 0.9, 0.88],
            table,
            table_height: rng.random_range(0.72..0.8),
        }
    }
}

/// The room box (seen from inside) and its textures.
#[derive(Debug, Clone)]
pub struct Room {
    pub min: Vec3,
    pub max: Vec3,
}

/// The static part of one recording: room, table, objects, light.
#[derive(Debug, Clone)]
pub struct Scene {
    pub style: SceneStyle,
    pub room: Room,
    /// Table parts first, then the objects.
    pub solids: Vec<Solid>,
    /// Indices into `solids` of the objects a hand may reach.
    pub objects: Vec<usize>,
    /// Point light position, world.
    pub light: Vec3,
    /// Height of the table top, world z.
    pub table_top: f64,
    /// Point on the table the wearer looks at when not reaching.
    pub focus: Vec3,
}

/// Footprint radius of an object for placement.
fn footprint(shape: &Shape) -> f64 {
    match *shape {
        Shape::Sphere { radius, .. } | Shape::Cylinder { radius, .. } => radius,
        Shape::Cuboid { half, .. } => (half.x * half.x + half.y * half.y).sqrt(),
        Shape::Capsule { radius, .. } => radius,
    }
}

fn random_object(rng: &mut impl Rng, x: f64, y: f64, top: f64) -> Shape {
    match rng.random_range(0..3) {
        0 => {
            let half = v3(
                rng.random_range(0.03..0.065),
                rng.random_range(0.03..0.065),
                rng.random_range(0.025..0.08),
            );
            Shape::cuboid(v3(x, y, top + half.z), half, rng.random_range(-0.8..0.8))
        }
        1 => Shape::Cylinder {
            base: v3(x, y, top),
            radius: rng.random_range(0.025..0.05),
            height: rng.random_range(0.06..0.18),
        },
        _ => {
            let radius = rng.random_range(0.03..0.055);
            Shape::Sphere {
                centre: v3(x, y, top + radius),
                radius,
            }
        }
    }
}

impl Scene {
    /// A recording's scene: the scene style, a table placed in front of the wearer and `n_objects` objects on it.
    pub fn random(style: &SceneStyle, n_objects: usize, rng: &mut impl Rng) -> Scene {
        let top = style.table_height;
        let front = rng.random_range(0.2..0.27);
        let depth = rng.random_range(0.7..0.9);
        let width = rng.random_range(1.2..1.6);
        let cx = rng.random_range(-0.1..0.1);
        let slab = 0.04;
        let mut solids = vec![Solid {
            shape: Shape::cuboid(
                v3(cx, front + depth / 2.0, top - slab / 2.0),
                v3(width / 2.0, depth / 2.0, slab / 2.0),
                0.0,
            ),
            texture: style.table.clone(),
            gloss: 0.15,
        }];
        let leg_h = (top - slab) / 2.0;
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            solids.push(Solid {
                shape: Shape::cuboid(
                    v3(
                        cx + sx * (width / 2.0 - 0.05),
                        front + depth / 2.0 + sy * (depth / 2.0 - 0.05),
                        leg_h,
                    ),
                    v3(0.025, 0.025, leg_h),
                    0.0,
                ),
                texture: Texture::Solid([0.25, 0.22, 0.2]),
                gloss: 0.0,
            });
        }
        let mut objects = Vec::new();
        let mut placed: Vec<(f64, f64, f64)> = Vec::new();
        let mut tries = 0;
        while objects.len() < n_objects && tries < 500 {
            tries += 1;
            let (x, y) = (
                rng.random_range(-0.22..0.38),
                front + rng.random_range(0.1..0.36),
            );
            let shape = random_object(rng, x, y, top);
            let r = footprint(&shape);
            if placed
                .iter()
                .any(|&(px, py, pr)| ((px - x).powi(2) + (py - y).powi(2)).sqrt() < pr + r + 0.04)
            {
                continue;
            }
            placed.push((x, y, r));
            objects.push(solids.len());
            solids.push(Solid {
                shape,
                texture: Texture::random_object(rng),
                gloss: rng.random_range(0.1..0.6),
            });
        }
        let room = Room {
            min: v3(
                -rng.random_range(1.2..2.0),
                -rng.random_range(1.0..1.5),
                0.0,
            ),
            max: v3(
                rng.random_range(1.2..2.0),
                front + depth + rng.random_range(0.3..1.2),
                rng.random_range(2.4..2.8),
            ),
        };
        Scene {
            style: style.clone(),
            light: v3(
                rng.random_range(-0.6..0.6),
                rng.random_range(0.2..0.8),
                room.max.z - 0.3,
            ),
            room,
            solids,
            objects,
            table_top: top,
            focus: v3(cx * 0.5 + 0.05, front + 0.25, top),
        }
    }

    /// A random point on the top of object `k` (an index into `objects`) where a fingertip can rest.
    pub fn touch_point(&self, k: usize, rng: &mut impl Rng) -> Vec3 {
        match self.solids[self.objects[k]].shape {
            Shape::Cuboid {
                centre,
                half,
                cos: c,
                sin: s,
            } => {
                let (u, v) = (
                    rng.random_range(-0.5..0.5) * half.x,
                    rng.random_range(-0.5..0.5) * half.y,
                );
                v3(
                    centre.x + c * u - s * v,
                    centre.y + s * u + c * v,
                    centre.z + half.z,
                )
            }
            Shape::Cylinder {
                base,
                radius,
                height,
            } => {
                let (a, r) = (
                    rng.random_range(0.0..std::f64::consts::TAU),
                    radius * rng.random_range(0.0..0.5),
                );
                v3(base.x + r * a.cos(), base.y + r * a.sin(), base.z + height)
            }
            Shape::Sphere { centre, radius } => {
                let n = v3(
                    rng.random_range(-0.3..0.3),
                    rng.random_range(-0.5..0.0),
                    1.0,
                )
                .normalized();
                centre + n * radius
            }
            Shape::Capsule { b, radius, .. } => b + v3(0.0, 0.0, radius),
        }
    }
}
