//! Small dense linear algebra for the local surface fits: a symmetric positive definite solve
//! that refuses ill-conditioned systems, and the smallest eigenvector of a 3 × 3 covariance.

use clem_geom::DVec3;

/// A pivot smaller than this fraction of its original diagonal entry means the system is
/// (numerically) singular: the fit's unknowns are not determined by the points.
const MIN_RELATIVE_PIVOT: f64 = 1e-7;

/// Solves `A x = b` for a symmetric positive definite `A` (only its lower triangle is read) by
/// Cholesky, or returns `None` when a pivot falls below [`MIN_RELATIVE_PIVOT`] of its diagonal.
pub(crate) fn solve_spd<const N: usize>(a: &[[f64; N]; N], b: &[f64; N]) -> Option<[f64; N]> {
    let mut l = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
            if i == j {
                let pivot = a[i][i] - s;
                if !(pivot > MIN_RELATIVE_PIVOT * a[i][i] && pivot.is_finite()) {
                    return None;
                }
                l[i][i] = pivot.sqrt();
            } else {
                l[i][j] = (a[i][j] - s) / l[j][j];
            }
        }
    }
    let mut y = [0.0; N];
    for i in 0..N {
        let s: f64 = (0..i).map(|k| l[i][k] * y[k]).sum();
        y[i] = (b[i] - s) / l[i][i];
    }
    let mut x = [0.0; N];
    for i in (0..N).rev() {
        let s: f64 = (i + 1..N).map(|k| l[k][i] * x[k]).sum();
        x[i] = (y[i] - s) / l[i][i];
    }
    Some(x)
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric 3 × 3 matrix (cyclic Jacobi
/// rotations), e.g. the normal of a point set from its covariance.
pub(crate) fn smallest_eigenvector(m: [[f64; 3]; 3]) -> DVec3 {
    let mut a = m;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..32 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let scale = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * scale || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            // signum(+0.0) = 1: a 45° rotation when the diagonal entries are equal.
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A ← Jᵀ A J with the rotation J in the (p, q) plane; V ← V J.
            for row in &mut a {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            // Rows p < q, taken apart to update them together.
            let (upper, lower) = a.split_at_mut(q);
            for (apk, aqk) in upper[p].iter_mut().zip(lower[0].iter_mut()) {
                let (x, y) = (*apk, *aqk);
                *apk = c * x - s * y;
                *aqk = s * x + c * y;
            }
            for row in &mut v {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let k = (0..3).fold(0, |best, i| if a[i][i] < a[best][best] { i } else { best });
    DVec3::new(v[0][k], v[1][k], v[2][k]).normalize_or(DVec3::Z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spd_solve_and_refusal() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let x_true = [1.0, -2.0, 0.5];
        let b: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| a[i][j] * x_true[j]).sum());
        let x = solve_spd(&a, &b).unwrap();
        for (got, want) in x.iter().zip(x_true) {
            assert!((got - want).abs() < 1e-14);
        }
        // Rank 2: the third row is the sum of the first two.
        let s = [[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [1.0, 1.0, 2.0]];
        assert!(solve_spd(&s, &[1.0, 1.0, 2.0]).is_none());
    }

    #[test]
    fn smallest_eigenvector_of_a_rotated_diagonal() {
        // Eigenvalues 5, 2, 0.1 along an orthonormal frame (e1, e2, e3).
        let e1 = DVec3::new(1.0, 2.0, 2.0) / 3.0;
        let e2 = DVec3::new(2.0, 1.0, -2.0) / 3.0;
        let e3 = e1.cross(e2);
        let mut m = [[0.0; 3]; 3];
        for (l, e) in [(5.0, e1), (2.0, e2), (0.1, e3)] {
            let e = e.to_array();
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] += l * e[i] * e[j];
                }
            }
        }
        let n = smallest_eigenvector(m);
        assert!((n.dot(e3).abs() - 1.0).abs() < 1e-12, "{n} vs {e3}");
        assert_eq!(
            smallest_eigenvector([[2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 1.0]]),
            DVec3::Z
        );
    }
}
