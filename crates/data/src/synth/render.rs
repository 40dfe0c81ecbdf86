//! A small ray caster: primary rays binned by screen tiles, one point light with hard shadows.

use super::geometry::{Pose, Vec3, v3};
use super::hand::ARM_SOLIDS;
use super::scene::{Room, Scene, SceneStyle, Solid};
use super::shapes::{Hit, Ray};
use super::texture::Rgb;
use crate::intrinsics::Intrinsics;

/// Shapes closer than this to the camera plane (metres) are not binned by projection.
const NEAR: f64 = 0.01;
/// Side of a square screen tile, pixels.
const TILE: usize = 16;

/// A rendered frame: RGB8 pixels and camera-frame depth z per pixel (metres).
#[derive(Debug, Clone)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    pub depth: Vec<f32>,
}

/// Solids that can shadow, grouped under one bounding sphere each.
struct Group {
    centre: Vec3,
    radius: f64,
    range: std::ops::Range<usize>,
}

fn ray_meets_sphere(ray: &Ray, c: Vec3, r: f64, t_max: f64) -> bool {
    let oc = c - ray.origin;
    let along = oc.dot(ray.dir);
    if along < -r || along - r > t_max {
        return false;
    }
    oc.dot(oc) - along * along <= r * r
}

/// Screen-space pixel box of a sphere (whole screen when it reaches the camera plane).
fn sphere_box(cam: &Pose, k: &Intrinsics, centre: Vec3, radius: f64) -> Option<[f64; 4]> {
    let c = cam.apply_inverse(centre);
    if c.z + radius <= NEAR {
        return None;
    }
    if c.z - radius <= NEAR {
        return Some([
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::INFINITY,
        ]);
    }
    let (z0, z1) = (c.z - radius, c.z + radius);
    let ext = |x: f64, f: f64, cc: f64| {
        let lo = ((x - radius) / z0).min((x - radius) / z1);
        let hi = ((x + radius) / z0).max((x + radius) / z1);
        (f * lo + cc, f * hi + cc)
    };
    let (x0, x1) = ext(c.x, k.fx, k.cx);
    let (y0, y1) = (ext(c.y, k.fy, k.cy).0, ext(c.y, k.fy, k.cy).1);
    Some([x0, y0, x1, y1])
}

/// Screen-space pixel box of a shape: the union of the boxes of its hull spheres.
fn screen_box(cam: &Pose, k: &Intrinsics, shape: &super::shapes::Shape) -> Option<[f64; 4]> {
    let (spheres, n) = shape.hull_spheres();
    let boxes: Vec<[f64; 4]> = spheres[..n]
        .iter()
        .filter_map(|&(c, r)| sphere_box(cam, k, c, r))
        .collect();
    if boxes.len() < n {
        // Part of the shape is behind the camera: keep it everywhere.
        return Some([
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::INFINITY,
        ]);
    }
    boxes.into_iter().reduce(|a, b| {
        [
            a[0].min(b[0]),
            a[1].min(b[1]),
            a[2].max(b[2]),
            a[3].max(b[3]),
        ]
    })
}

/// The room seen from inside: the hit on its walls, floor or ceiling and that surface's colour.
fn room_hit(room: &Room, style: &SceneStyle, ray: &Ray) -> (Hit, Rgb) {
    let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
    let (lo, hi) = (room.min.to_array(), room.max.to_array());
    let mut best = (f64::INFINITY, 0, 1.0);
    for i in 0..3 {
        if d[i].abs() > 1e-12 {
            let (bound, side) = if d[i] > 0.0 {
                (hi[i], -1.0)
            } else {
                (lo[i], 1.0)
            };
            let t = (bound - o[i]) / d[i];
            if t < best.0 {
                best = (t, i, side);
            }
        }
    }
    let (t, axis, side) = best;
    let p = ray.origin + ray.dir * t;
    let mut n = [0.0; 3];
    n[axis] = side;
    let (uv, colour) = match (axis, side > 0.0) {
        (2, true) => ((p.x, p.y), style.floor.sample(p.x, p.y)),
        (2, false) => ((p.x, p.y), style.ceiling),
        (0, _) => ((p.y, p.z), style.wall.sample(p.y, p.z)),
        _ => ((p.x, p.z), style.wall.sample(p.x, p.z)),
    };
    (
        Hit {
            t,
            normal: v3(n[0], n[1], n[2]),
            uv,
        },
        colour,
    )
}

/// Renders `scene` plus the `dynamic` solids (arm and hand) from camera pose `cam` (camera to world).
pub fn render(scene: &Scene, dynamic: &[Solid], cam: &Pose, k: &Intrinsics) -> Frame {
    let (w, h) = (k.width as usize, k.height as usize);
    let solids: Vec<&Solid> = scene.solids.iter().chain(dynamic).collect();
    let groups = shadow_groups(scene, dynamic);
    let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let mut tiles: Vec<Vec<usize>> = vec![Vec::new(); tw * th];
    for (i, s) in solids.iter().enumerate() {
        let Some([x0, y0, x1, y1]) = screen_box(cam, k, &s.shape) else {
            continue;
        };
        let tx = |x: f64| (x.max(0.0) as usize / TILE).min(tw - 1);
        let ty = |y: f64| (y.max(0.0) as usize / TILE).min(th - 1);
        if x1 < 0.0 || y1 < 0.0 || x0 >= w as f64 || y0 >= h as f64 {
            continue;
        }
        for y in ty(y0)..=ty(y1) {
            for x in tx(x0)..=tx(x1) {
                tiles[y * tw + x].push(i);
            }
        }
    }
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![0f32; w * h];
    for py in 0..h {
        for px in 0..w {
            let dc = v3(
                (px as f64 + 0.5 - k.cx) / k.fx,
                (py as f64 + 0.5 - k.cy) / k.fy,
                1.0,
            );
            let ray = Ray {
                origin: cam.t,
                dir: cam.r.apply(dc).normalized(),
            };
            let (mut hit, mut colour) = room_hit(&scene.room, &scene.style, &ray);
            let mut gloss = 0.0;
            for &i in &tiles[(py / TILE) * tw + px / TILE] {
                if let Some(hh) = solids[i].shape.intersect(&ray, hit.t) {
                    hit = hh;
                    colour = solids[i].texture.sample(hh.uv.0, hh.uv.1);
                    gloss = solids[i].gloss;
                }
            }
            let p = ray.origin + ray.dir * hit.t;
            let lit = shade(
                scene, &solids, &groups, p, hit.normal, ray.dir, colour, gloss,
            );
            let o = (py * w + px) * 3;
            for c in 0..3 {
                rgb[o + c] = (lit[c].clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            }
            depth[py * w + px] = (hit.t * dc.z / dc.norm()) as f32;
        }
    }
    Frame {
        width: w,
        height: h,
        rgb,
        depth,
    }
}

/// The shadow casters: each object, the arm (the first `ARM_SOLIDS` dynamic solids) and the hand.
fn shadow_groups(scene: &Scene, dynamic: &[Solid]) -> Vec<Group> {
    let mut ranges: Vec<std::ops::Range<usize>> = scene.objects.iter().map(|&i| i..i + 1).collect();
    let n = scene.solids.len();
    let arm = ARM_SOLIDS.min(dynamic.len());
    ranges.push(n..n + arm);
    ranges.push(n + arm..n + dynamic.len());
    let all: Vec<&Solid> = scene.solids.iter().chain(dynamic).collect();
    ranges
        .into_iter()
        .filter(|r| !r.is_empty())
        .map(|range| {
            let pts: Vec<(Vec3, f64)> = all[range.clone()]
                .iter()
                .map(|s| s.shape.bounds())
                .collect();
            let centre =
                pts.iter().fold(Vec3::default(), |a, &(c, _)| a + c) * (1.0 / pts.len() as f64);
            let radius = pts
                .iter()
                .map(|&(c, r)| (c - centre).norm() + r)
                .fold(0.0, f64::max);
            Group {
                centre,
                radius,
                range,
            }
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn shade(
    scene: &Scene,
    solids: &[&Solid],
    groups: &[Group],
    p: Vec3,
    n: Vec3,
    view: Vec3,
    albedo: Rgb,
    gloss: f32,
) -> Rgb {
    let to_light = scene.light - p;
    let dist = to_light.norm();
    let l = to_light * (1.0 / dist);
    let n = if n.dot(view) > 0.0 { -n } else { n };
    let lambert = n.dot(l).max(0.0);
    let mut visible = lambert > 0.0;
    if visible {
        let ray = Ray {
            origin: p + n * 1e-4,
            dir: l,
        };
        visible = !groups.iter().any(|g| {
            ray_meets_sphere(&ray, g.centre, g.radius, dist)
                && solids[g.range.clone()]
                    .iter()
                    .any(|s| s.shape.intersect(&ray, dist).is_some())
        });
    }
    let direct = if visible { lambert * 0.75 } else { 0.0 };
    let ambient = 0.32 + 0.12 * n.z;
    let half = (l - view).normalized();
    let spec = if visible {
        f64::from(gloss) * n.dot(half).max(0.0).powi(32)
    } else {
        0.0
    };
    albedo.map(|a| (f64::from(a) * (ambient + direct) + spec) as f32)
}
