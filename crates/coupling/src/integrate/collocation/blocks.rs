//! The stage matrices by block elimination of their sparse, diagonally dominant rows.
//!
//! A multibody state is poses and twists: a pose's derivative (`p' = v`, `q' = 1/2 w q`) reads
//! its own group's pose and twist only, so the rows of `M - c h J` for the 28 pose states of the
//! MacPherson corner have at most 6 entries off the diagonal and are dominated by it, and among
//! themselves they form blocks of at most 4 (a quaternion). Eliminating them first leaves a
//! dense Schur complement of the 24 twists:
//!
//! ```text
//! [ A_aa A_ab ] [ x_a ]   [ r_a ]      S = A_bb - A_ba A_aa^-1 A_ab,
//! [ A_ba A_bb ] [ x_b ] = [ r_b ],     S x_b = r_b - A_ba A_aa^-1 r_a,  x_a = A_aa^-1 (r_a - A_ab x_b)
//! ```
//!
//! `A_aa` is block diagonal and diagonally dominant, so the elimination is as stable as the
//! partial pivoting of the whole matrix it replaces ([`PackedLu`] on `S`). Which rows qualify
//! is read from the matrix itself (exact zeros: a finite-difference column of a pose derivative
//! is exactly zero in the other groups' states), so any system gets it where its rows allow.
//! The factorisation keeps `P = S^-1 [I, -A_ba A_aa^-1]` (its columns solved for at once, row
//! by row), so that `x_b = P r` is one product over the right-hand side and a solve runs no
//! triangular substitution; `x_a` follows block by block.

use super::PackedLu;
use std::cell::RefCell;

/// Below this many states the dense factorisation is kept.
const MIN_STATES: usize = 16;
/// A row is eliminated first if it has at most this many entries off the diagonal...
const MAX_ROW_ENTRIES: usize = 8;
/// ... and its block (rows linked by entries among themselves) at most this many rows.
const MAX_BLOCK: usize = 8;

/// A factorisation by block elimination (module documentation); real when `im` is empty.
pub(super) struct BlockLu {
    n: usize,
    complex: bool,
    /// The kept states (the Schur complement's), in order.
    kept: Vec<usize>,
    blocks: Vec<Block>,
    /// `x_b = P r`: `P = S^-1 [I, -A_ba A_aa^-1]` in the states' order, `kept x n`
    /// column-major (re, im). A solve is then one dense product, whose columns are contiguous
    /// and vectorise, where the triangular solves of `S` with `A_ba`'s product took about five
    /// instructions per multiply-add (callgrind, the MacPherson corner).
    p_re: Vec<f64>,
    p_im: Vec<f64>,
    scratch: RefCell<Scratch>,
    /// The widest vector instructions this processor has (detected once, at the
    /// factorisation): the solve's loops are compiled for them too and run there.
    arch: pulp::Arch,
}

/// A block of eliminated rows: their states, the block's inverse, and `E = A_aa^-1 A_ab` on the
/// kept columns their rows touch.
struct Block {
    rows: Vec<usize>,
    /// `A_PP^-1`, column-major (re, im).
    inverse_re: Vec<f64>,
    inverse_im: Vec<f64>,
    /// Positions in `kept` of the columns of `A_ab` that are nonzero in these rows.
    columns: Vec<usize>,
    /// `E` on those columns, column-major (rows x columns), re and im.
    e_re: Vec<f64>,
    e_im: Vec<f64>,
}

/// A solve's intermediate vectors, sized at the factorisation.
struct Scratch {
    /// `A_aa^-1 r_a`, in block order (re, im).
    y_re: Vec<f64>,
    y_im: Vec<f64>,
    /// The kept part of the solution (re, im).
    x_re: Vec<f64>,
    x_im: Vec<f64>,
}

impl BlockLu {
    /// The factorisation of the column-major `n x n` matrix `re` (+ i `im`; `im` empty for a
    /// real one), or `None` where too few rows qualify or a factor is singular.
    pub(super) fn new(n: usize, re: &[f64], im: &[f64]) -> Option<Self> {
        let complex = !im.is_empty();
        let blocks = eliminated_blocks(n, re, im)?;
        let mut eliminated = vec![false; n];
        for &i in blocks.iter().flatten() {
            eliminated[i] = true;
        }
        let kept: Vec<usize> = (0..n).filter(|&i| !eliminated[i]).collect();
        let nb = kept.len();
        let at = |part: &[f64], i: usize, j: usize| if part.is_empty() { 0.0 } else { part[j * n + i] };
        // S starts as A_bb
        let mut s_re: Vec<f64> = (0..nb * nb).map(|x| at(re, kept[x % nb], kept[x / nb])).collect();
        let mut s_im: Vec<f64> = if complex { (0..nb * nb).map(|x| at(im, kept[x % nb], kept[x / nb])).collect() } else { Vec::new() };
        let (mut ba_re, mut ba_im) = (Vec::new(), Vec::new());
        // `F = A_ba A_aa^-1` by eliminated state (kept-length columns, re then im), with the states
        let mut f_columns: Vec<(usize, Vec<f64>, Vec<f64>)> = Vec::with_capacity(n - nb);
        let mut factored = Vec::with_capacity(blocks.len());
        for rows in blocks {
            let s = rows.len();
            let block_re: Vec<f64> = (0..s * s).map(|x| at(re, rows[x % s], rows[x / s])).collect();
            let block_im: Vec<f64> = if complex { (0..s * s).map(|x| at(im, rows[x % s], rows[x / s])).collect() } else { Vec::new() };
            let lu = PackedLu::new(s, block_re, block_im)?;
            let (mut inverse_re, mut inverse_im) = (vec![0.0; s * s], vec![0.0; if complex { s * s } else { 0 }]);
            for c in 0..s {
                let unit: Vec<f64> = (0..s).map(|r| f64::from(u8::from(r == c))).collect();
                if complex {
                    lu.solve_complex((&unit, &vec![0.0; s]), (&mut inverse_re[c * s..c * s + s], &mut inverse_im[c * s..c * s + s]));
                } else {
                    lu.solve(&unit, &mut inverse_re[c * s..c * s + s]);
                }
            }
            let columns: Vec<usize> = kept
                .iter()
                .enumerate()
                .filter(|&(_, &j)| rows.iter().any(|&i| at(re, i, j) != 0.0 || at(im, i, j) != 0.0))
                .map(|(k, _)| k)
                .collect();
            // E = A_aa^-1 A_ab on those columns
            let (mut e_re, mut e_im) = (vec![0.0; s * columns.len()], vec![0.0; if complex { s * columns.len() } else { 0 }]);
            for (c, &k) in columns.iter().enumerate() {
                let b_re: Vec<f64> = rows.iter().map(|&i| at(re, i, kept[k])).collect();
                if complex {
                    let b_im: Vec<f64> = rows.iter().map(|&i| at(im, i, kept[k])).collect();
                    lu.solve_complex((&b_re, &b_im), (&mut e_re[c * s..c * s + s], &mut e_im[c * s..c * s + s]));
                } else {
                    lu.solve(&b_re, &mut e_re[c * s..c * s + s]);
                }
            }
            // S -= A_ba E, column by column of E
            for &i in &rows {
                for &j in &kept {
                    ba_re.push(at(re, j, i));
                    if complex {
                        ba_im.push(at(im, j, i));
                    }
                }
            }
            let first = ba_re.len() - s * nb;
            for (c, &k) in columns.iter().enumerate() {
                for r in 0..s {
                    let (er, ei) = (e_re[c * s + r], if complex { e_im[c * s + r] } else { 0.0 });
                    if er == 0.0 && ei == 0.0 {
                        continue;
                    }
                    let column = first + r * nb..first + (r + 1) * nb;
                    let target = &mut s_re[k * nb..(k + 1) * nb];
                    if complex {
                        let target_im = &mut s_im[k * nb..(k + 1) * nb];
                        for (((tr, ti), ar), ai) in
                            target.iter_mut().zip(target_im.iter_mut()).zip(&ba_re[column.clone()]).zip(&ba_im[column.clone()])
                        {
                            *tr -= ar * er - ai * ei;
                            *ti -= ar * ei + ai * er;
                        }
                    } else {
                        for (t, a) in target.iter_mut().zip(&ba_re[column.clone()]) {
                            *t -= a * er;
                        }
                    }
                }
            }
            // F's columns of this block's states: sum_r A_ba[:, r] A_PP^-1[r, c]
            for (c, &state) in rows.iter().enumerate() {
                let (mut fr, mut fi) = (vec![0.0; nb], vec![0.0; if complex { nb } else { 0 }]);
                for r in 0..s {
                    let column = first + r * nb..first + (r + 1) * nb;
                    let (vr, vi) = (inverse_re[c * s + r], if complex { inverse_im[c * s + r] } else { 0.0 });
                    if complex {
                        for (((tr, ti), ar), ai) in fr.iter_mut().zip(fi.iter_mut()).zip(&ba_re[column.clone()]).zip(&ba_im[column]) {
                            *tr += ar * vr - ai * vi;
                            *ti += ar * vi + ai * vr;
                        }
                    } else {
                        for (t, a) in fr.iter_mut().zip(&ba_re[column]) {
                            *t += a * vr;
                        }
                    }
                }
                f_columns.push((state, fr, fi));
            }
            factored.push(Block { rows, inverse_re, inverse_im, columns, e_re, e_im });
        }
        let schur = PackedLu::new(nb, s_re, s_im)?;
        // P = S^-1 R, R = [e_k for the kept states, -F for the eliminated ones], solved for all
        // of R's columns at once (row-major, so the substitutions run along whole rows)
        let imaginary = usize::from(complex);
        let (mut r_re, mut r_im) = (vec![0.0; nb * n], vec![0.0; nb * n * imaginary]);
        for (k, &j) in kept.iter().enumerate() {
            r_re[k * n + j] = 1.0;
        }
        for (state, fr, fi) in &f_columns {
            for k in 0..nb {
                r_re[k * n + state] = -fr[k];
                if complex {
                    r_im[k * n + state] = -fi[k];
                }
            }
        }
        schur.solve_rows(n, &mut r_re, &mut r_im);
        let (mut p_re, mut p_im) = (vec![0.0; nb * n], vec![0.0; nb * n * imaginary]);
        for k in 0..nb {
            for j in 0..n {
                p_re[j * nb + k] = r_re[k * n + j];
                if complex {
                    p_im[j * nb + k] = r_im[k * n + j];
                }
            }
        }
        let na = n - nb;
        let scratch =
            Scratch { y_re: vec![0.0; na], y_im: vec![0.0; na * imaginary], x_re: vec![0.0; nb], x_im: vec![0.0; nb * imaginary] };
        Some(BlockLu { n, complex, kept, blocks: factored, p_re, p_im, scratch: RefCell::new(scratch), arch: pulp::Arch::new() })
    }

    /// `x = A^-1 b` for a real factorisation.
    pub(super) fn solve(&self, b: &[f64], x: &mut [f64]) {
        self.solve_parts((b, None), (x, None));
    }

    /// `x = A^-1 b` for a complex factorisation, real and imaginary parts apart.
    pub(super) fn solve_complex(&self, b: (&[f64], &[f64]), x: (&mut [f64], &mut [f64])) {
        self.solve_parts((b.0, Some(b.1)), (x.0, Some(x.1)));
    }

    /// The solve, its loops in the widest vectors the processor has ([`pulp::Arch`]: AVX2 on
    /// x86-64 where present, four lanes where the baseline has two). The same operations on each
    /// entry in the same order, so the same bits on every processor.
    fn solve_parts(&self, b: (&[f64], Option<&[f64]>), x: (&mut [f64], Option<&mut [f64]>)) {
        self.arch.dispatch(
            #[inline(always)]
            || self.solve_parts_here(b, x),
        )
    }

    #[inline(always)]
    fn solve_parts_here(&self, b: (&[f64], Option<&[f64]>), x: (&mut [f64], Option<&mut [f64]>)) {
        let (n, complex, nb) = (self.n, self.complex, self.kept.len());
        let mut guard = self.scratch.borrow_mut();
        let Scratch { y_re, y_im, x_re: kx_re, x_im: kx_im } = &mut *guard;
        let (r_re, r_im) = (b.0, b.1.unwrap_or(&[]));
        // x_b = P r, column by column
        kx_re.fill(0.0);
        if complex {
            kx_im.fill(0.0);
            let (kr, ki) = (&mut kx_re[..nb], &mut kx_im[..nb]);
            for (j, (pr, pi)) in self.p_re.chunks_exact(nb).zip(self.p_im.chunks_exact(nb)).enumerate().take(n) {
                let (br, bi) = (r_re[j], r_im[j]);
                for (((xr, xi), ar), ai) in kr.iter_mut().zip(ki.iter_mut()).zip(pr).zip(pi) {
                    *xr += ar * br - ai * bi;
                    *xi += ar * bi + ai * br;
                }
            }
        } else {
            let kr = &mut kx_re[..nb];
            for (j, pr) in self.p_re.chunks_exact(nb).enumerate().take(n) {
                let br = r_re[j];
                for (x, a) in kr.iter_mut().zip(pr) {
                    *x += a * br;
                }
            }
        }
        let (x_re, mut x_im) = x;
        for (k, &j) in self.kept.iter().enumerate() {
            x_re[j] = kx_re[k];
            if let Some(xi) = x_im.as_deref_mut() {
                xi[j] = kx_im[k];
            }
        }
        // x_a = A_aa^-1 r_a - E x_b, block by block
        let mut offset = 0;
        for block in &self.blocks {
            let size = block.rows.len();
            let y = &mut y_re[offset..offset + size];
            y.fill(0.0);
            if complex {
                let yi = &mut y_im[offset..offset + size];
                yi.fill(0.0);
                for (c, &i) in block.rows.iter().enumerate() {
                    let (br, bi) = (r_re[i], r_im[i]);
                    let column = c * size..(c + 1) * size;
                    for (((yr, yi), ar), ai) in
                        y.iter_mut().zip(yi.iter_mut()).zip(&block.inverse_re[column.clone()]).zip(&block.inverse_im[column])
                    {
                        *yr += ar * br - ai * bi;
                        *yi += ar * bi + ai * br;
                    }
                }
            } else {
                for (c, &i) in block.rows.iter().enumerate() {
                    let br = r_re[i];
                    for (yr, a) in y.iter_mut().zip(&block.inverse_re[c * size..(c + 1) * size]) {
                        *yr += a * br;
                    }
                }
            }
            for (r, &i) in block.rows.iter().enumerate() {
                let (mut vr, mut vi) = (y_re[offset + r], if complex { y_im[offset + r] } else { 0.0 });
                for (c, &k) in block.columns.iter().enumerate() {
                    let (er, xr) = (block.e_re[c * size + r], kx_re[k]);
                    if complex {
                        let (ei, xi) = (block.e_im[c * size + r], kx_im[k]);
                        vr -= er * xr - ei * xi;
                        vi -= er * xi + ei * xr;
                    } else {
                        vr -= er * xr;
                    }
                }
                x_re[i] = vr;
                if let Some(xi) = x_im.as_deref_mut() {
                    xi[i] = vi;
                }
            }
            offset += size;
        }
    }
}

/// The blocks of rows to eliminate first (module documentation), or `None` where fewer than a
/// quarter of the rows qualify.
fn eliminated_blocks(n: usize, re: &[f64], im: &[f64]) -> Option<Vec<Vec<usize>>> {
    if n < MIN_STATES {
        return None;
    }
    let magnitude = |i: usize, j: usize| {
        let (r, m) = (re[j * n + i], if im.is_empty() { 0.0 } else { im[j * n + i] });
        (r * r + m * m).sqrt()
    };
    // sparse rows dominated by their diagonal
    let candidate: Vec<bool> = (0..n)
        .map(|i| {
            let (mut entries, mut off) = (0, 0.0);
            for j in (0..n).filter(|&j| j != i) {
                let a = magnitude(i, j);
                if a != 0.0 {
                    entries += 1;
                    off += a;
                }
            }
            entries <= MAX_ROW_ENTRIES && magnitude(i, i) > off
        })
        .collect();
    // blocks: candidates linked by entries between them (union-find)
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for i in (0..n).filter(|&i| candidate[i]) {
        for j in (0..n).filter(|&j| j != i && candidate[j]) {
            if magnitude(i, j) != 0.0 {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                parent[a] = b;
            }
        }
    }
    let mut blocks: Vec<Vec<usize>> = Vec::new();
    let mut block_of = vec![usize::MAX; n];
    for i in (0..n).filter(|&i| candidate[i]) {
        let r = root(&mut parent, i);
        if block_of[r] == usize::MAX {
            block_of[r] = blocks.len();
            blocks.push(Vec::new());
        }
        blocks[block_of[r]].push(i);
    }
    blocks.retain(|b| b.len() <= MAX_BLOCK);
    let eliminated: usize = blocks.iter().map(Vec::len).sum();
    (4 * eliminated >= n).then_some(blocks)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20-state matrix shaped like a multibody stage matrix (8 sparse rows in blocks of 1 and
    /// 3, dominated by their diagonal; 12 dense rows): the block elimination's solutions equal
    /// the dense factorisation's to 1e-13, real and complex.
    #[test]
    fn block_elimination_solves_as_the_dense_factorisation() {
        let n = 20;
        let mut re = vec![0.0; n * n];
        let mut im = vec![0.0; n * n];
        let value = |i: usize, j: usize| ((i * 7 + j * 13) % 17) as f64 / 17.0 - 0.4;
        for i in 0..n {
            for j in 0..n {
                let sparse = i < 8;
                let linked = match i {
                    0..=4 => j == i || j == 8 + i,
                    5..=7 => (5..=7).contains(&j) || j == 14 || j == 15,
                    _ => true,
                };
                if !sparse || linked {
                    re[j * n + i] = if i == j { 4.0 + value(i, j) } else { 0.3 * value(i, j) };
                    im[j * n + i] = if sparse { 0.1 * value(j, i) } else { 0.2 * value(j, i) };
                }
            }
        }
        let blocks = eliminated_blocks(n, &re, &[]).expect("structured");
        assert_eq!(blocks.iter().map(Vec::len).sum::<usize>(), 8);
        assert!(blocks.iter().any(|b| b.len() == 3));
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let c: Vec<f64> = (0..n).map(|i| (i as f64 * 1.3).cos()).collect();
        let dense = PackedLu::new(n, re.clone(), Vec::new()).unwrap();
        let blocked = BlockLu::new(n, &re, &[]).unwrap();
        let (mut x, mut y) = (vec![0.0; n], vec![0.0; n]);
        dense.solve(&b, &mut x);
        blocked.solve(&b, &mut y);
        for (p, q) in x.iter().zip(&y) {
            assert!((p - q).abs() < 1e-13, "{p} {q}");
        }
        let dense = PackedLu::new(n, re.clone(), im.clone()).unwrap();
        let blocked = BlockLu::new(n, &re, &im).unwrap();
        let (mut xr, mut xi, mut yr, mut yi) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        dense.solve_complex((&b, &c), (&mut xr, &mut xi));
        blocked.solve_complex((&b, &c), (&mut yr, &mut yi));
        for k in 0..n {
            assert!((xr[k] - yr[k]).abs() < 1e-13 && (xi[k] - yi[k]).abs() < 1e-13, "{k}: {} {} / {} {}", xr[k], xi[k], yr[k], yi[k]);
        }
        // too few sparse rows, or too small: dense
        assert!(eliminated_blocks(n, &vec![1.0; n * n], &[]).is_none());
        assert!(eliminated_blocks(8, &re[..64], &[]).is_none());
    }
}
