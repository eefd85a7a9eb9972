//! The absorbing chain's linear system `(I - P) E = 1`, solved strongly-connected component by
//! component: dense elimination for small components, Gauss-Seidel for large ones.

use super::VerifyError;

/// Solves `E[s] = Σ_c w_c (cost_c + E[succ_c(s)])`, `E[target] = 0`, on the states marked
/// `good` (a set closed under successors from which the target is reached almost surely), the
/// choices `c` of a round having probabilities `weights` (under `sequential` the pairs, each
/// `1/P`, each of cost 1).
pub(super) fn expected_steps(
    count: usize,
    weights: &[f64],
    costs: &[f64],
    succ: &[u32],
    good: &[bool],
    target: Option<usize>,
) -> Result<Vec<Option<f64>>, VerifyError> {
    let mut e: Vec<Option<f64>> = vec![None; count];
    let Some(target) = target else { return Ok(e) };
    let pairs = weights.len();
    let sccs = tarjan(count, pairs, succ, good);
    // Σ w_c cost_c, exactly 1 when every cost is 1 (the sequential chain's 1).
    let mean_cost = if costs.iter().all(|&c| c == 1.0) {
        1.0
    } else {
        weights.iter().zip(costs).map(|(w, c)| w * c).sum()
    };
    let mut pos = vec![usize::MAX; count];
    for comp in sccs {
        if comp.len() == 1 && comp[0] as usize == target {
            e[target] = Some(0.0);
            continue;
        }
        for (i, &v) in comp.iter().enumerate() {
            pos[v as usize] = i;
        }
        let k = comp.len();
        let in_comp = |w: u32, pos: &[usize]| pos[w as usize] != usize::MAX;
        // Right-hand side: 1 + p Σ E[outside successors]; every successor outside the component
        // is already solved (Tarjan emits sinks first).
        let mut rhs = vec![mean_cost; k];
        for (i, &v) in comp.iter().enumerate() {
            let out = &succ[v as usize * pairs..(v as usize + 1) * pairs];
            for (&w, &p) in out.iter().zip(weights) {
                if !in_comp(w, &pos) {
                    rhs[i] += p * e[w as usize].unwrap_or(f64::NAN);
                }
            }
        }
        let x = if k <= 600 {
            let mut a = vec![0.0f64; k * k];
            for (i, &v) in comp.iter().enumerate() {
                a[i * k + i] += 1.0;
                let out = &succ[v as usize * pairs..(v as usize + 1) * pairs];
                for (&w, &p) in out.iter().zip(weights) {
                    if in_comp(w, &pos) {
                        a[i * k + pos[w as usize]] -= p;
                    }
                }
            }
            solve_dense(&mut a, &mut rhs, k)
        } else {
            gauss_seidel(&comp, weights, succ, &pos, &rhs)?
        };
        for (i, &v) in comp.iter().enumerate() {
            e[v as usize] = Some(x[i]);
            pos[v as usize] = usize::MAX;
        }
    }
    Ok(e)
}

fn solve_dense(a: &mut [f64], b: &mut [f64], k: usize) -> Vec<f64> {
    for col in 0..k {
        let piv = (col..k)
            .max_by(|&i, &j| a[i * k + col].abs().total_cmp(&a[j * k + col].abs()))
            .unwrap_or(col);
        if piv != col {
            for c in 0..k {
                a.swap(col * k + c, piv * k + c);
            }
            b.swap(col, piv);
        }
        let d = a[col * k + col];
        for row in col + 1..k {
            let f = a[row * k + col] / d;
            if f != 0.0 {
                for c in col..k {
                    a[row * k + c] -= f * a[col * k + c];
                }
                b[row] -= f * b[col];
            }
        }
    }
    let mut x = vec![0.0; k];
    for row in (0..k).rev() {
        let mut s = b[row];
        for c in row + 1..k {
            s -= a[row * k + c] * x[c];
        }
        x[row] = s / a[row * k + row];
    }
    x
}

fn gauss_seidel(
    comp: &[u32],
    weights: &[f64],
    succ: &[u32],
    pos: &[usize],
    rhs: &[f64],
) -> Result<Vec<f64>, VerifyError> {
    let pairs = weights.len();
    let k = comp.len();
    let mut x = vec![0.0f64; k];
    let max_sweeps = 200_000;
    let mut change = f64::INFINITY;
    for sweep in 0..max_sweeps {
        let mut delta: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for (i, &v) in comp.iter().enumerate() {
            let mut s = rhs[i];
            let mut selfw = 0.0;
            let out = &succ[v as usize * pairs..(v as usize + 1) * pairs];
            for (&w, &p) in out.iter().zip(weights) {
                let j = pos[w as usize];
                if j == usize::MAX {
                    continue;
                }
                if j == i {
                    selfw += p;
                } else {
                    s += p * x[j];
                }
            }
            let new = s / (1.0 - selfw);
            delta = delta.max((new - x[i]).abs());
            scale = scale.max(new.abs());
            x[i] = new;
        }
        change = delta / scale.max(1.0);
        if change < 1e-13 {
            return Ok(x);
        }
        if sweep + 1 == max_sweeps {
            break;
        }
    }
    Err(VerifyError::Solver {
        size: k,
        change,
        sweeps: max_sweeps,
    })
}

/// Strongly connected components of the subgraph on `include`, in reverse topological order
/// (a component comes after every component it can reach). Iterative Tarjan.
fn tarjan(count: usize, pairs: usize, succ: &[u32], include: &[bool]) -> Vec<Vec<u32>> {
    const UNSEEN: u32 = u32::MAX;
    let mut index = vec![UNSEEN; count];
    let mut low = vec![0u32; count];
    let mut on_stack = vec![false; count];
    let mut stack: Vec<u32> = Vec::new();
    let mut calls: Vec<(u32, usize)> = Vec::new();
    let mut counter = 0u32;
    let mut out = Vec::new();
    for root in 0..count {
        if !include[root] || index[root] != UNSEEN {
            continue;
        }
        index[root] = counter;
        low[root] = counter;
        counter += 1;
        stack.push(root as u32);
        on_stack[root] = true;
        calls.push((root as u32, 0));
        while let Some(&mut (v, ref mut edge)) = calls.last_mut() {
            let vu = v as usize;
            if *edge < pairs {
                let w = succ[vu * pairs + *edge] as usize;
                *edge += 1;
                if !include[w] {
                    continue;
                }
                if index[w] == UNSEEN {
                    index[w] = counter;
                    low[w] = counter;
                    counter += 1;
                    stack.push(w as u32);
                    on_stack[w] = true;
                    calls.push((w as u32, 0));
                } else if on_stack[w] {
                    low[vu] = low[vu].min(index[w]);
                }
            } else {
                calls.pop();
                if let Some(&(u, _)) = calls.last() {
                    low[u as usize] = low[u as usize].min(low[vu]);
                }
                if low[vu] == index[vu] {
                    let mut comp = Vec::new();
                    while let Some(w) = stack.pop() {
                        on_stack[w as usize] = false;
                        comp.push(w);
                        if w == v {
                            break;
                        }
                    }
                    out.push(comp);
                }
            }
        }
    }
    out
}
