//! ORB-SLAM's model scores, which `ModelChoice::Auto` compares to choose between the
//! homography and the essential matrix. Uses no other pipeline module.

use opencv::core::Point2f;

fn apply_h(h: &[[f64; 3]; 3], p: Point2f) -> Option<(f64, f64)> {
    let (x, y) = (f64::from(p.x), f64::from(p.y));
    let w = h[2][0] * x + h[2][1] * y + h[2][2];
    if w.abs() < 1e-12 {
        return None;
    }
    Some((
        (h[0][0] * x + h[0][1] * y + h[0][2]) / w,
        (h[1][0] * x + h[1][1] * y + h[1][2]) / w,
    ))
}

fn inverse3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if det.abs() < 1e-15 {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            let (a, b) = ((j + 1) % 3, (j + 2) % 3);
            let (c, d) = ((i + 1) % 3, (i + 2) % 3);
            *v = (m[a][c] * m[b][d] - m[a][d] * m[b][c]) / det;
        }
    }
    Some(inv)
}

/// ORB-SLAM's homography score (σ = 1 px): symmetric transfer errors against χ²(2) = 5.991.
pub(super) fn score_homography(h: &[[f64; 3]; 3], p1: &[Point2f], p2: &[Point2f]) -> f64 {
    const TH: f64 = 5.991;
    let Some(hi) = inverse3(h) else { return 0.0 };
    let mut score = 0.0;
    for (&a, &b) in p1.iter().zip(p2) {
        let (Some(fa), Some(bb)) = (apply_h(h, a), apply_h(&hi, b)) else {
            continue;
        };
        let e2 = (fa.0 - f64::from(b.x)).powi(2) + (fa.1 - f64::from(b.y)).powi(2);
        let e1 = (bb.0 - f64::from(a.x)).powi(2) + (bb.1 - f64::from(a.y)).powi(2);
        if e2 < TH && e1 < TH {
            score += (TH - e2) + (TH - e1);
        }
    }
    score
}

/// ORB-SLAM's fundamental score (σ = 1 px): point-to-epipolar-line errors against χ²(1) = 3.841,
/// scored with the homography's 5.991 so both scores are comparable.
pub(super) fn score_fundamental(f: &[[f64; 3]; 3], p1: &[Point2f], p2: &[Point2f]) -> f64 {
    const TH: f64 = 3.841;
    const GAMMA: f64 = 5.991;
    let mut score = 0.0;
    for (&a, &b) in p1.iter().zip(p2) {
        let (x1, y1, x2, y2) = (
            f64::from(a.x),
            f64::from(a.y),
            f64::from(b.x),
            f64::from(b.y),
        );
        let l2 = [
            f[0][0] * x1 + f[0][1] * y1 + f[0][2],
            f[1][0] * x1 + f[1][1] * y1 + f[1][2],
            f[2][0] * x1 + f[2][1] * y1 + f[2][2],
        ];
        let l1 = [
            f[0][0] * x2 + f[1][0] * y2 + f[2][0],
            f[0][1] * x2 + f[1][1] * y2 + f[2][1],
            f[0][2] * x2 + f[1][2] * y2 + f[2][2],
        ];
        let n2 = l2[0] * l2[0] + l2[1] * l2[1];
        let n1 = l1[0] * l1[0] + l1[1] * l1[1];
        if n1 < 1e-18 || n2 < 1e-18 {
            continue;
        }
        let e2 = (l2[0] * x2 + l2[1] * y2 + l2[2]).powi(2) / n2;
        let e1 = (l1[0] * x1 + l1[1] * y1 + l1[2]).powi(2) / n1;
        if e2 < TH && e1 < TH {
            score += (GAMMA - e2) + (GAMMA - e1);
        }
    }
    score
}

/// `F = K⁻ᵀ E K⁻¹`.
pub(super) fn fundamental_from_essential(e: &[[f64; 3]; 3], k: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let ki = inverse3(k).unwrap_or([[0.0; 3]; 3]);
    let mut tmp = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            tmp[i][j] = (0..3).map(|m| e[i][m] * ki[m][j]).sum();
        }
    }
    let mut f = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            f[i][j] = (0..3).map(|m| ki[m][i] * tmp[m][j]).sum();
        }
    }
    f
}
