//! Ray-castable primitives: spheres, capsules, yawed boxes, upright cylinders.

use super::geometry::{Vec3, v3};

/// Hits closer than this along a ray are ignored (self-intersection guard).
const T_MIN: f64 = 1e-6;

/// A ray with a unit direction.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

/// Where a ray meets a surface: distance, outward unit normal, surface coordinates in metres.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub t: f64,
    pub normal: Vec3,
    pub uv: (f64, f64),
}

/// A solid primitive in world coordinates.
#[derive(Debug, Clone)]
pub enum Shape {
    /// Sphere of centre and radius.
    Sphere { centre: Vec3, radius: f64 },
    /// Segment a-b swept by a sphere of `radius`.
    Capsule { a: Vec3, b: Vec3, radius: f64 },
    /// Box of centre and half extents, turned about the vertical (z) axis by the angle of cosine
    /// `cos` and sine `sin` (build it with `Shape::cuboid`).
    Cuboid {
        centre: Vec3,
        half: Vec3,
        cos: f64,
        sin: f64,
    },
    /// Vertical cylinder standing on `base` (its bottom centre), with a flat top.
    Cylinder {
        base: Vec3,
        radius: f64,
        height: f64,
    },
}

fn rotate_z(p: Vec3, c: f64, s: f64) -> Vec3 {
    v3(c * p.x - s * p.y, s * p.x + c * p.y, p.z)
}

fn sphere_t(oc: Vec3, dir: Vec3, radius: f64) -> Option<f64> {
    let b = oc.dot(dir);
    let c = oc.dot(oc) - radius * radius;
    let h = b * b - c;
    if h < 0.0 {
        return None;
    }
    let sq = h.sqrt();
    [-b - sq, -b + sq].into_iter().find(|&t| t > T_MIN)
}

impl Shape {
    /// A box of centre and half extents turned by `yaw` radians about the vertical axis.
    pub fn cuboid(centre: Vec3, half: Vec3, yaw: f64) -> Shape {
        let (sin, cos) = yaw.sin_cos();
        Shape::Cuboid {
            centre,
            half,
            cos,
            sin,
        }
    }

    /// A bounding sphere (centre, radius).
    pub fn bounds(&self) -> (Vec3, f64) {
        match *self {
            Shape::Sphere { centre, radius } => (centre, radius),
            Shape::Capsule { a, b, radius } => (a.lerp(b, 0.5), (b - a).norm() * 0.5 + radius),
            Shape::Cuboid { centre, half, .. } => (centre, half.norm()),
            Shape::Cylinder {
                base,
                radius,
                height,
            } => (
                base + v3(0.0, 0.0, height * 0.5),
                (radius * radius + height * height * 0.25).sqrt(),
            ),
        }
    }

    /// Spheres (centre, radius) whose convex hull contains the shape; up to 8, the rest unused.
    pub fn hull_spheres(&self) -> ([(Vec3, f64); 8], usize) {
        let mut out = [(Vec3::default(), 0.0); 8];
        let n = match *self {
            Shape::Sphere { centre, radius } => {
                out[0] = (centre, radius);
                1
            }
            Shape::Capsule { a, b, radius } => {
                out[0] = (a, radius);
                out[1] = (b, radius);
                2
            }
            Shape::Cuboid {
                centre,
                half,
                cos,
                sin,
            } => {
                for (i, o) in out.iter_mut().enumerate() {
                    let sign = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
                    let corner = v3(sign(1) * half.x, sign(2) * half.y, sign(4) * half.z);
                    *o = (centre + rotate_z(corner, cos, sin), 0.0);
                }
                8
            }
            Shape::Cylinder {
                base,
                radius,
                height,
            } => {
                out[0] = (base, radius);
                out[1] = (base + v3(0.0, 0.0, height), radius);
                2
            }
        };
        (out, n)
    }

    /// The nearest hit along `ray` with T_MIN < t < t_max.
    pub fn intersect(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        let hit = match *self {
            Shape::Sphere { centre, radius } => {
                let t = sphere_t(ray.origin - centre, ray.dir, radius)?;
                let n = (ray.origin + ray.dir * t - centre) * (1.0 / radius);
                Some(Hit {
                    t,
                    normal: n,
                    uv: (n.y.atan2(n.x) * radius, n.z * radius),
                })
            }
            Shape::Capsule { a, b, radius } => capsule(ray, a, b, radius),
            Shape::Cuboid {
                centre,
                half,
                cos,
                sin,
            } => cuboid(ray, centre, half, cos, sin),
            Shape::Cylinder {
                base,
                radius,
                height,
            } => cylinder(ray, base, radius, height),
        }?;
        (hit.t < t_max).then_some(hit)
    }
}

fn capsule(ray: &Ray, a: Vec3, b: Vec3, radius: f64) -> Option<Hit> {
    let ba = b - a;
    let oa = ray.origin - a;
    let baba = ba.dot(ba);
    let bard = ba.dot(ray.dir);
    let baoa = ba.dot(oa);
    let aa = baba - bard * bard;
    let mut t = None;
    if aa > 1e-12 {
        let bb = baba * ray.dir.dot(oa) - baoa * bard;
        let cc = baba * oa.dot(oa) - baoa * baoa - radius * radius * baba;
        let h = bb * bb - aa * cc;
        if h >= 0.0 {
            let tc = (-bb - h.sqrt()) / aa;
            let y = baoa + tc * bard;
            if y > 0.0 && y < baba && tc > T_MIN {
                t = Some(tc);
            }
        }
    }
    if t.is_none() {
        let ta = sphere_t(oa, ray.dir, radius);
        let tb = sphere_t(ray.origin - b, ray.dir, radius);
        t = match (ta, tb) {
            (Some(x), Some(y)) => Some(x.min(y)),
            (x, y) => x.or(y),
        };
    }
    let t = t?;
    let pa = ray.origin + ray.dir * t - a;
    let h = (pa.dot(ba) / baba.max(1e-12)).clamp(0.0, 1.0);
    let normal = (pa - ba * h).normalized();
    Some(Hit {
        t,
        normal,
        uv: (h, 0.0),
    })
}

fn cuboid(ray: &Ray, centre: Vec3, half: Vec3, cos: f64, sin: f64) -> Option<Hit> {
    let o = rotate_z(ray.origin - centre, cos, -sin);
    let d = rotate_z(ray.dir, cos, -sin);
    let (o, d, h) = (o.to_array(), d.to_array(), half.to_array());
    let (mut t0, mut t1, mut axis, mut sign) = (f64::NEG_INFINITY, f64::INFINITY, 0, 1.0);
    for i in 0..3 {
        if d[i].abs() < 1e-12 {
            if o[i].abs() > h[i] {
                return None;
            }
            continue;
        }
        let (mut a, mut b) = ((-h[i] - o[i]) / d[i], (h[i] - o[i]) / d[i]);
        let mut s = -1.0;
        if a > b {
            std::mem::swap(&mut a, &mut b);
            s = 1.0;
        }
        if a > t0 {
            t0 = a;
            axis = i;
            sign = s;
        }
        t1 = t1.min(b);
    }
    if t0 > t1 || t0 <= T_MIN {
        return None;
    }
    let mut n = [0.0; 3];
    n[axis] = sign;
    let p = [o[0] + d[0] * t0, o[1] + d[1] * t0, o[2] + d[2] * t0];
    let uv = match axis {
        0 => (p[1], p[2]),
        1 => (p[0], p[2]),
        _ => (p[0], p[1]),
    };
    Some(Hit {
        t: t0,
        normal: rotate_z(v3(n[0], n[1], n[2]), cos, sin),
        uv,
    })
}

fn cylinder(ray: &Ray, base: Vec3, radius: f64, height: f64) -> Option<Hit> {
    let o = ray.origin - base;
    let d = ray.dir;
    let mut best: Option<Hit> = None;
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-12 {
        let b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - radius * radius;
        let h = b * b - a * c;
        if h >= 0.0 {
            let t = (-b - h.sqrt()) / a;
            let z = o.z + d.z * t;
            if t > T_MIN && (0.0..=height).contains(&z) {
                let p = o + d * t;
                let normal = v3(p.x / radius, p.y / radius, 0.0);
                best = Some(Hit {
                    t,
                    normal,
                    uv: (p.y.atan2(p.x) * radius, z),
                });
            }
        }
    }
    if d.z.abs() > 1e-12 {
        let t = (height - o.z) / d.z;
        let p = o + d * t;
        if t > T_MIN && p.x * p.x + p.y * p.y <= radius * radius && best.is_none_or(|b| t < b.t) {
            best = Some(Hit {
                t,
                normal: v3(0.0, 0.0, 1.0),
                uv: (p.x, p.y),
            });
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn down_ray(x: f64, y: f64) -> Ray {
        Ray {
            origin: v3(x, y, 2.0),
            dir: v3(0.0, 0.0, -1.0),
        }
    }

    #[test]
    fn primitives_are_hit_where_expected() {
        let s = Shape::Sphere {
            centre: v3(0.0, 0.0, 0.0),
            radius: 0.5,
        };
        assert!((s.intersect(&down_ray(0.0, 0.0), 10.0).unwrap().t - 1.5).abs() < 1e-12);
        assert!(s.intersect(&down_ray(0.6, 0.0), 10.0).is_none());
        let c = Shape::Capsule {
            a: v3(-1.0, 0.0, 0.0),
            b: v3(1.0, 0.0, 0.0),
            radius: 0.1,
        };
        assert!((c.intersect(&down_ray(0.5, 0.0), 10.0).unwrap().t - 1.9).abs() < 1e-12);
        assert!(
            (c.intersect(&down_ray(1.05, 0.0), 10.0).unwrap().t
                - (2.0 - (0.01f64 - 0.0025).sqrt()))
            .abs()
                < 1e-9
        );
        let b = Shape::cuboid(
            v3(0.0, 0.0, 0.0),
            v3(0.2, 0.1, 0.3),
            std::f64::consts::FRAC_PI_2,
        );
        // Turned a quarter: its x extent is now 0.1.
        assert!(b.intersect(&down_ray(0.15, 0.0), 10.0).is_none());
        let hit = b.intersect(&down_ray(0.05, 0.15), 10.0).unwrap();
        assert!((hit.t - 1.7).abs() < 1e-12 && (hit.normal.z - 1.0).abs() < 1e-12);
        let cy = Shape::Cylinder {
            base: v3(0.0, 0.0, 0.0),
            radius: 0.1,
            height: 0.4,
        };
        assert!((cy.intersect(&down_ray(0.05, 0.0), 10.0).unwrap().t - 1.6).abs() < 1e-12);
        let side = Ray {
            origin: v3(-1.0, 0.0, 0.2),
            dir: v3(1.0, 0.0, 0.0),
        };
        assert!((cy.intersect(&side, 10.0).unwrap().t - 0.9).abs() < 1e-12);
        assert!(cy.intersect(&side, 0.5).is_none());
    }
}
