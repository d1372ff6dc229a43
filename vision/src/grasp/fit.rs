//! Least-squares shape fits on point sets: planes (PCA) and cylinders of known radius.

use nalgebra::{Matrix3, Matrix4, Point3, SymmetricEigen, Vector2, Vector3, Vector4};

/// Result of [`pca`]: centroid, covariance eigenvalues (ascending) and their eigenvectors.
pub type Pca = (Point3<f64>, [f64; 3], [Vector3<f64>; 3]);

/// Centroid and eigen-decomposition of the covariance, eigenvalues ascending.
pub fn pca(points: &[Point3<f64>]) -> Option<Pca> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p.coords - c;
        cov += d * d.transpose();
    }
    cov /= n;
    let eig = SymmetricEigen::new(cov);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|a, b| eig.eigenvalues[*a].total_cmp(&eig.eigenvalues[*b]));
    let vals = idx.map(|i| eig.eigenvalues[i].max(0.0));
    let vecs = idx.map(|i| eig.eigenvectors.column(i).into_owned());
    Some((Point3::from(c), vals, vecs))
}

/// A fitted plane.
#[derive(Debug, Clone, Copy)]
pub struct PlaneFit {
    /// A point on the plane (centroid of the inliers).
    pub centroid: Point3<f64>,
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// RMS distance of the inliers, metres.
    pub rms_m: f64,
    /// Fraction of the input points that are inliers.
    pub inlier_fraction: f64,
}

/// Fits a plane, then refits on the points within a shrinking band around
/// it (8, 4, 2, 1 × `inlier_m`) so that a minority of off-plane points is shed.
pub fn fit_plane(points: &[Point3<f64>], inlier_m: f64) -> Option<(PlaneFit, Vec<Point3<f64>>)> {
    let (mut c, _, mut v) = pca(points)?;
    let mut inliers: Vec<Point3<f64>> = points.to_vec();
    for band in [8.0, 4.0, 2.0, 1.0, 1.0] {
        let inlier_m = inlier_m * band;
        let n = v[0];
        inliers = points
            .iter()
            .filter(|p| (*p - c).dot(&n).abs() < inlier_m)
            .copied()
            .collect();
        let (c2, _, v2) = pca(&inliers)?;
        c = c2;
        v = v2;
    }
    let n = v[0];
    let rms = (inliers.iter().map(|p| (p - c).dot(&n).powi(2)).sum::<f64>() / inliers.len() as f64)
        .sqrt();
    Some((
        PlaneFit {
            centroid: c,
            normal: n,
            rms_m: rms,
            inlier_fraction: inliers.len() as f64 / points.len() as f64,
        },
        inliers,
    ))
}

/// A fitted cylinder of known radius.
#[derive(Debug, Clone, Copy)]
pub struct CylinderFit {
    /// A point on the axis.
    pub axis_point: Point3<f64>,
    /// Unit axis direction.
    pub axis: Vector3<f64>,
    /// RMS of (distance to axis − radius) over the inliers, metres.
    pub rms_m: f64,
    /// Fraction of the input points that are inliers.
    pub inlier_fraction: f64,
}

/// Two unit vectors (u, a × u) completing unit vector `a` to a right-handed
/// orthonormal basis; u = a × x (a × y when `a` is close to x), normalised.
pub(crate) fn orthonormal_pair(a: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if a.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = a.cross(&helper).normalize();
    (u, a.cross(&u))
}

/// Centre of the circle through `points` in the least-squares sense of
/// Kåsa's algebraic fit (`x² + y² + D x + E y + F = 0`); `None` for fewer
/// than 3 points or points on a line.
pub fn circle_centre(points: &[Vector2<f64>]) -> Option<Vector2<f64>> {
    if points.len() < 3 {
        return None;
    }
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for p in points {
        let row = Vector3::new(p.x, p.y, 1.0);
        ata += row * row.transpose();
        atb += row * -(p.x * p.x + p.y * p.y);
    }
    let def = ata.lu().solve(&atb)?;
    let centre = Vector2::new(-def.x / 2.0, -def.y / 2.0);
    centre.iter().all(|c| c.is_finite()).then_some(centre)
}

/// Gauss–Newton fit of a cylinder with radius `radius_m` to surface points.
///
/// `away` points from the visible surface into the object (e.g. the viewing
/// direction); the initial axis lies `radius_m` behind the centroid along it.
pub fn fit_cylinder(
    points: &[Point3<f64>],
    radius_m: f64,
    away: &Vector3<f64>,
    inlier_m: f64,
) -> Option<CylinderFit> {
    let (c0, _, v) = pca(points)?;
    let mut a = v[2];
    let push = (away - a * away.dot(&a)).normalize();
    let mut c = c0 + push * (radius_m * 0.85);
    let mut weights: Vec<bool> = vec![true; points.len()];
    for iter in 0..12 {
        let (u, w) = orthonormal_pair(&a);
        // JᵀJ's upper triangle, row by row (mirrored below): the same
        // products and sums as the full matrix, in 10 entries instead of 16.
        let mut jtj_upper = [0.0f64; 10];
        let mut jtr = Vector4::zeros();
        for (p, keep) in points.iter().zip(&weights) {
            if !keep {
                continue;
            }
            let d = p - c;
            let along = d.dot(&a);
            let q = d - a * along;
            let dist = q.norm();
            if dist < 1e-9 {
                continue;
            }
            let qh = q / dist;
            let r = dist - radius_m;
            let j = Vector4::new(
                -qh.dot(&u),
                -qh.dot(&w),
                -along * qh.dot(&u),
                -along * qh.dot(&w),
            );
            let mut k = 0;
            for row in 0..4 {
                for col in row..4 {
                    jtj_upper[k] += j[row] * j[col];
                    k += 1;
                }
            }
            jtr += j * r;
        }
        let t = jtj_upper;
        let jtj = Matrix4::new(
            t[0], t[1], t[2], t[3], //
            t[1], t[4], t[5], t[6], //
            t[2], t[5], t[7], t[8], //
            t[3], t[6], t[8], t[9],
        );
        let step = jtj.try_inverse()? * (-jtr);
        c += u * step[0] + w * step[1];
        a = (a + u * step[2] + w * step[3]).normalize();
        if iter >= 3 {
            // Drop points of neighbouring surfaces once the fit has converged roughly.
            for (p, keep) in points.iter().zip(weights.iter_mut()) {
                let d = p - c;
                let q = d - a * d.dot(&a);
                *keep = (q.norm() - radius_m).abs() < inlier_m;
            }
        }
        if step.norm() < 1e-9 && iter >= 4 {
            break;
        }
    }
    let mut sum = 0.0;
    let mut n = 0usize;
    for (p, keep) in points.iter().zip(&weights) {
        if *keep {
            let d = p - c;
            let q = d - a * d.dot(&a);
            sum += (q.norm() - radius_m).powi(2);
            n += 1;
        }
    }
    if n < 10 {
        return None;
    }
    Some(CylinderFit {
        axis_point: c,
        axis: a,
        rms_m: (sum / n as f64).sqrt(),
        inlier_fraction: n as f64 / points.len() as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_centre_recovers_a_circle_from_an_arc() {
        let (c, r) = (Vector2::new(0.031, -0.017), 0.032);
        // A 200° arc, the radius off by ±0.3 mm in turn.
        let arc: Vec<Vector2<f64>> = (0..40)
            .map(|i| {
                let a = -0.3 + 3.49 * i as f64 / 39.0;
                let ri = r + if i % 2 == 0 { 3e-4 } else { -3e-4 };
                c + Vector2::new(a.cos(), a.sin()) * ri
            })
            .collect();
        let got = circle_centre(&arc).unwrap();
        assert!((got - c).norm() < 1e-4, "{got}");
        let line = [
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 1.0),
            Vector2::new(2.0, 2.0),
        ];
        assert_eq!(circle_centre(&line), None);
        assert_eq!(circle_centre(&arc[..2]), None);
    }

    #[test]
    fn cylinder_fit_recovers_a_tilted_axis_from_its_top_half() {
        let axis = Vector3::new(1.0, 0.2, 0.1).normalize();
        let (u, w) = orthonormal_pair(&axis);
        let centre = Point3::new(0.05, -0.02, 0.9);
        let r = 0.032;
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..30 {
                let t = -0.07 + 0.14 * i as f64 / 59.0;
                let ang = -1.1 + 2.2 * j as f64 / 29.0;
                // The camera looks along +z; the visible half faces -z.
                let radial = -(u * ang.cos() * u.z.signum() + w * ang.sin());
                pts.push(centre + axis * t + radial * r);
            }
        }
        let fit = fit_cylinder(&pts, r, &Vector3::z(), 0.003).unwrap();
        assert!(
            fit.axis.dot(&axis).abs() > (0.01f64).to_radians().cos(),
            "{}",
            fit.axis
        );
        let d = fit.axis_point - centre;
        assert!((d - axis * d.dot(&axis)).norm() < 1e-6);
        assert!(fit.rms_m < 1e-6);
    }

    #[test]
    fn plane_fit_ignores_a_wall_beside_the_face() {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                pts.push(Point3::new(i as f64 * 0.002, j as f64 * 0.002, 1.0));
            }
        }
        for i in 0..40 {
            for k in 0..10 {
                pts.push(Point3::new(0.08, i as f64 * 0.002, 1.0 + k as f64 * 0.004));
            }
        }
        let (fit, _) = fit_plane(&pts, 0.002).unwrap();
        assert!(fit.normal.z.abs() > 0.99999, "{}", fit.normal);
        assert!(fit.rms_m < 1e-9);
    }
}
