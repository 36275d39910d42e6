//! A small dense linear program solver: two-phase simplex with Bland's rule (no cycling), for the
//! contact-force problems of a handful of feet. Deterministic: the same problem gives the same
//! bits. Problems are given as `min c.x` over `x >= 0` with rows `a.x (<= | =) b`.

/// How a row constrains the variables.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Row {
    /// `a.x <= b`
    AtMost,
    /// `a.x = b`
    Equal,
}

/// The solution of a feasible, bounded program.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    pub x: Vec<f64>,
    pub objective: f64,
}

/// Why a program has no solution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LpError {
    Infeasible,
    Unbounded,
}

const EPS: f64 = 1e-10;
/// Pivots before giving up (Bland's rule terminates; this only guards against rounding loops).
const MAX_PIVOTS: usize = 10_000;

/// Minimises `c.x` subject to the rows `(a, kind, b)` and `x >= 0`.
pub fn minimise(c: &[f64], rows: &[(Vec<f64>, Row, f64)]) -> Result<Solution, LpError> {
    let n = c.len();
    let m = rows.len();
    // Columns: n structural, one slack per inequality, one artificial per row that needs it.
    let slacks = rows.iter().filter(|r| r.1 == Row::AtMost).count();
    let mut needs_art = Vec::with_capacity(m);
    for (_, kind, b) in rows {
        needs_art.push(*kind == Row::Equal || *b < 0.0);
    }
    let arts = needs_art.iter().filter(|&&x| x).count();
    let width = n + slacks + arts + 1;
    let rhs = width - 1;
    let mut t = vec![0.0; m * width];
    let mut basis = vec![0usize; m];
    let (mut s_col, mut a_col) = (n, n + slacks);
    for (i, (a, kind, b)) in rows.iter().enumerate() {
        let sign = if *b < 0.0 { -1.0 } else { 1.0 };
        let row = &mut t[i * width..(i + 1) * width];
        for (j, v) in a.iter().enumerate().take(n) {
            row[j] = sign * v;
        }
        row[rhs] = sign * b;
        if *kind == Row::AtMost {
            row[s_col] = sign;
            if !needs_art[i] {
                basis[i] = s_col;
            }
            s_col += 1;
        }
        if needs_art[i] {
            row[a_col] = 1.0;
            basis[i] = a_col;
            a_col += 1;
        }
    }
    let first_art = n + slacks;
    // Phase 1: minimise the sum of the artificials.
    if arts > 0 {
        let mut cost = vec![0.0; width - 1];
        for c in cost.iter_mut().skip(first_art) {
            *c = 1.0;
        }
        run_simplex(&mut t, &mut basis, m, width, &cost, width - 1)?;
        let infeasibility: f64 = (0..m)
            .filter(|&i| basis[i] >= first_art)
            .map(|i| t[i * width + rhs])
            .sum();
        if infeasibility > 1e-8 {
            return Err(LpError::Infeasible);
        }
        // Drive zero-level artificials out of the basis where a structural column can replace them.
        for i in 0..m {
            if basis[i] >= first_art
                && let Some(j) = (0..first_art).find(|&j| t[i * width + j].abs() > 1e-9)
            {
                pivot(&mut t, &mut basis, m, width, i, j);
            }
        }
    }
    // Phase 2 over the structural and slack columns only.
    let mut cost = vec![0.0; width - 1];
    cost[..n].copy_from_slice(c);
    run_simplex(&mut t, &mut basis, m, width, &cost, first_art)?;
    let mut x = vec![0.0; n];
    for i in 0..m {
        if basis[i] < n {
            x[basis[i]] = t[i * width + rhs];
        }
    }
    let objective = c.iter().zip(&x).map(|(a, b)| a * b).sum();
    Ok(Solution { x, objective })
}

/// Simplex iterations minimising `cost` over columns `0..allowed`.
fn run_simplex(
    t: &mut [f64],
    basis: &mut [usize],
    m: usize,
    width: usize,
    cost: &[f64],
    allowed: usize,
) -> Result<(), LpError> {
    let rhs = width - 1;
    // Which columns are basic, and the rows whose basic column costs something: a row of zero
    // cost takes a zero (of either sign) from a reduced cost, which changes none of the
    // comparisons below, so summing only the costly rows makes the same pivots.
    let mut basic = vec![false; width];
    let mut costly: Vec<usize> = Vec::with_capacity(m);
    for _ in 0..MAX_PIVOTS {
        basic.iter_mut().for_each(|b| *b = false);
        for &b in basis.iter() {
            basic[b] = true;
        }
        costly.clear();
        costly.extend((0..m).filter(|&i| cost[basis[i]] != 0.0));
        // Reduced costs: c_j - c_B B^-1 A_j; Bland: the first improving column.
        let mut entering = None;
        for j in 0..allowed {
            if basic[j] {
                continue;
            }
            let mut r = cost[j];
            for &i in &costly {
                r -= cost[basis[i]] * t[i * width + j];
            }
            if r < -EPS {
                entering = Some(j);
                break;
            }
        }
        let Some(j) = entering else {
            return Ok(());
        };
        let mut leaving: Option<(usize, f64)> = None;
        for i in 0..m {
            let a = t[i * width + j];
            if a > EPS {
                let ratio = t[i * width + rhs] / a;
                let better = match leaving {
                    None => true,
                    Some((k, best)) => {
                        ratio < best - 1e-12 || (ratio <= best + 1e-12 && basis[i] < basis[k])
                    }
                };
                if better {
                    leaving = Some((i, ratio));
                }
            }
        }
        let Some((i, _)) = leaving else {
            return Err(LpError::Unbounded);
        };
        pivot(t, basis, m, width, i, j);
    }
    Err(LpError::Infeasible)
}

fn pivot(t: &mut [f64], basis: &mut [usize], m: usize, width: usize, row: usize, col: usize) {
    let p = t[row * width + col];
    for k in 0..width {
        t[row * width + k] /= p;
    }
    for i in 0..m {
        if i == row {
            continue;
        }
        let f = t[i * width + col];
        if f != 0.0 {
            for k in 0..width {
                t[i * width + k] -= f * t[row * width + k];
            }
        }
    }
    basis[row] = col;
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_textbook_program() {
        // max 3x + 5y s.t. x <= 4, 2y <= 12, 3x + 2y <= 18: optimum (2, 6), 36.
        let s = minimise(
            &[-3.0, -5.0],
            &[
                (vec![1.0, 0.0], Row::AtMost, 4.0),
                (vec![0.0, 2.0], Row::AtMost, 12.0),
                (vec![3.0, 2.0], Row::AtMost, 18.0),
            ],
        )
        .expect("feasible");
        assert!((s.objective + 36.0).abs() < 1e-9);
        assert!((s.x[0] - 2.0).abs() < 1e-9 && (s.x[1] - 6.0).abs() < 1e-9);
    }

    #[test]
    fn equalities_and_negative_right_hand_sides() {
        // min x + y s.t. x + y = 2, x - y <= -1 (y >= x + 1): optimum 2 at x <= 0.5.
        let s = minimise(
            &[1.0, 1.0],
            &[
                (vec![1.0, 1.0], Row::Equal, 2.0),
                (vec![1.0, -1.0], Row::AtMost, -1.0),
            ],
        )
        .expect("feasible");
        assert!((s.objective - 2.0).abs() < 1e-9);
        assert!(s.x[1] >= s.x[0] + 1.0 - 1e-9);
        assert_eq!(
            minimise(&[1.0], &[(vec![1.0], Row::AtMost, -1.0)]),
            Err(LpError::Infeasible)
        );
    }

    proptest! {
        /// On random two-variable programs, the optimum is no worse than any grid point that is
        /// feasible, and it is feasible itself.
        #[test]
        fn optimum_beats_every_feasible_grid_point(
            c in proptest::collection::vec(-3.0f64..3.0, 2),
            rows in proptest::collection::vec((-2.0f64..2.0, -2.0f64..2.0, 0.5f64..4.0), 1..5),
        ) {
            // Keep it bounded with x, y <= 5.
            let mut all: Vec<(Vec<f64>, Row, f64)> = rows.iter().map(|&(a, b, r)| (vec![a, b], Row::AtMost, r)).collect();
            all.push((vec![1.0, 0.0], Row::AtMost, 5.0));
            all.push((vec![0.0, 1.0], Row::AtMost, 5.0));
            let s = minimise(&c, &all).expect("the origin is feasible");
            for (a, _, b) in &all {
                prop_assert!(a[0] * s.x[0] + a[1] * s.x[1] <= b + 1e-7);
            }
            for gx in 0..=20 {
                for gy in 0..=20 {
                    let (x, y) = (f64::from(gx) * 0.25, f64::from(gy) * 0.25);
                    if all.iter().all(|(a, _, b)| a[0] * x + a[1] * y <= *b) {
                        prop_assert!(s.objective <= c[0] * x + c[1] * y + 1e-7);
                    }
                }
            }
        }
    }
}
