//! The rows of the MPC's QP: their bounds for one call, their products
//! with the plan, and their proximal maps (see [`super`]).

use super::kernels::{axpy, dot};
use super::{Mpc, MpcDims};
use crate::scalar::Scalar;

impl<T: Scalar, const NU: usize, const NC: usize> Mpc<'_, T, NU, NC> {
    /// `upper_r = e_r (b_r - g_r' sig0_j)`, with `b_r` the state bound less
    /// `g_r' x_ref` (state rows) or the actuator slack (input rows).
    pub(super) fn bounds(&self, x_ref: &[T], sig0: &[T], upper: &mut [T], d: &MpcDims) {
        let ns = self.limited.len();
        for ((up_j, e_j), sig_j) in upper
            .chunks_exact_mut(d.rpb)
            .zip(self.row_scale.chunks_exact(d.rpb))
            .zip(sig0.chunks_exact(d.ny))
        {
            let (s_sig, u_sig) = sig_j.split_at(ns.min(sig_j.len()));
            let (up_s, up_u) = up_j.split_at_mut(d.rs.min(up_j.len()));
            let (e_s, e_u) = e_j.split_at(d.rs.min(e_j.len()));
            for (((o, e), g), h) in up_s
                .iter_mut()
                .zip(e_s)
                .zip(self.state_rows.chunks_exact(ns.max(1)))
                .zip(self.state_bounds)
            {
                let mut b = *h;
                for ((gi, si), xi) in g.iter().zip(s_sig).zip(self.limited) {
                    let xr = x_ref.get(usize::from(*xi)).copied().unwrap_or(T::ZERO);
                    b -= *gi * (xr + *si);
                }
                *o = *e * b;
            }
            for (((o, e), g), h) in up_u
                .iter_mut()
                .zip(e_u)
                .zip(self.constraints.g.iter())
                .zip(self.input_slack.iter())
            {
                let mut b = *h;
                for (gi, si) in g.iter().zip(u_sig) {
                    b -= *gi * *si;
                }
                *o = *e * b;
            }
        }
    }

    /// `zt_r = e_r g_r' sig_j`.
    pub(super) fn rows(&self, sig: &[T], zt: &mut [T], d: &MpcDims) {
        let ns = self.limited.len();
        for ((z_j, e_j), sig_j) in zt
            .chunks_exact_mut(d.rpb)
            .zip(self.row_scale.chunks_exact(d.rpb))
            .zip(sig.chunks_exact(d.ny))
        {
            let (s_sig, u_sig) = sig_j.split_at(ns.min(sig_j.len()));
            let (z_s, z_u) = z_j.split_at_mut(d.rs.min(z_j.len()));
            let (e_s, e_u) = e_j.split_at(d.rs.min(e_j.len()));
            for ((o, e), g) in z_s
                .iter_mut()
                .zip(e_s)
                .zip(self.state_rows.chunks_exact(ns.max(1)))
            {
                let mut acc = T::ZERO;
                for (gi, si) in g.iter().zip(s_sig) {
                    acc += *gi * *si;
                }
                *o = *e * acc;
            }
            for ((o, e), g) in z_u.iter_mut().zip(e_u).zip(self.constraints.g.iter()) {
                let mut acc = T::ZERO;
                for (gi, si) in g.iter().zip(u_sig) {
                    acc += *gi * *si;
                }
                *o = *e * acc;
            }
        }
    }

    /// `sig_j = sum_r e_r w_r g_r` (the transpose of [`Mpc::rows`]).
    pub(super) fn rows_transposed(&self, w: &[T], sig: &mut [T], d: &MpcDims) {
        let ns = self.limited.len();
        for ((w_j, e_j), sig_j) in w
            .chunks_exact(d.rpb)
            .zip(self.row_scale.chunks_exact(d.rpb))
            .zip(sig.chunks_exact_mut(d.ny))
        {
            sig_j.fill(T::ZERO);
            let (s_sig, u_sig) = sig_j.split_at_mut(ns.min(d.ny));
            let (w_s, w_u) = w_j.split_at(d.rs.min(w_j.len()));
            let (e_s, e_u) = e_j.split_at(d.rs.min(e_j.len()));
            for ((wr, e), g) in w_s
                .iter()
                .zip(e_s)
                .zip(self.state_rows.chunks_exact(ns.max(1)))
            {
                let v = *e * *wr;
                for (si, gi) in s_sig.iter_mut().zip(g) {
                    *si += *gi * v;
                }
            }
            for ((wr, e), g) in w_u.iter().zip(e_u).zip(self.constraints.g.iter()) {
                let v = *e * *wr;
                for (si, gi) in u_sig.iter_mut().zip(g) {
                    *si += *gi * v;
                }
            }
        }
    }

    /// One pass over the rows, block by block, fusing three steps of the
    /// iteration (see [`super`]): with `sig` the signals of `x~`, each row's
    /// `z~_r = e_r g_r' sig_j`, the relaxed `z` and `y` updates with its
    /// proximal map, and its share `e_r (rho z_r - y_r) g_r` of the next
    /// iteration's `A~'(rho z - y)`, written into `back` (signal space, as
    /// [`Mpc::rows_transposed`] writes it). The operations and their order
    /// per row are those of the separate passes, so the bits are too; the
    /// entries of `g_r` are loaded once for both products.
    pub(super) fn rows_prox(
        &self,
        sig: &[T],
        back: &mut [T],
        z: &mut [T],
        y: &mut [T],
        upper: &[T],
        d: &MpcDims,
    ) {
        let ns = self.limited.len();
        let s = &self.settings;
        let one_minus = T::ONE - s.alpha;
        let mut penalty = self.penalty.chunks_exact(d.rs.max(1));
        let soft = !self.penalty.is_empty();
        for (((((now, back_j), z_j), y_j), u_j), e_j) in sig
            .chunks_exact(d.ny)
            .zip(back.chunks_exact_mut(d.ny))
            .zip(z.chunks_exact_mut(d.rpb))
            .zip(y.chunks_exact_mut(d.rpb))
            .zip(upper.chunks_exact(d.rpb))
            .zip(self.row_scale.chunks_exact(d.rpb))
        {
            back_j.fill(T::ZERO);
            let (now_s, now_u) = now.split_at(ns.min(now.len()));
            let (next_s, next_u) = back_j.split_at_mut(ns.min(d.ny));
            let (z_s, z_u) = z_j.split_at_mut(d.rs.min(z_j.len()));
            let (y_s, y_u) = y_j.split_at_mut(d.rs.min(y_j.len()));
            let (u_s, u_u) = u_j.split_at(d.rs.min(u_j.len()));
            let (e_s, e_u) = e_j.split_at(d.rs.min(e_j.len()));
            let mu_j = if soft { penalty.next() } else { None };
            let rows_s = self.state_rows.chunks_exact(ns.max(1));
            for (i, ((((zr, yr), ur), e), g)) in z_s
                .iter_mut()
                .zip(y_s.iter_mut())
                .zip(u_s)
                .zip(e_s)
                .zip(rows_s)
                .enumerate()
            {
                let zt = *e * dot(g, now_s);
                let zh = s.alpha * zt + one_minus * *zr;
                let v = zh + *yr * s.inv_rho;
                let next = match mu_j.and_then(|m| m.get(i)) {
                    Some(mu) => {
                        let thr = *mu * s.inv_rho;
                        if v <= *ur {
                            v
                        } else if v <= *ur + thr {
                            *ur
                        } else {
                            v - thr
                        }
                    }
                    None => clip(v, *ur),
                };
                *yr += s.rho * (zh - next);
                *zr = next;
                let w = s.rho * *zr - *yr;
                axpy(g, *e * w, next_s);
            }
            for ((((zr, yr), ur), e), g) in z_u
                .iter_mut()
                .zip(y_u.iter_mut())
                .zip(u_u)
                .zip(e_u)
                .zip(self.constraints.g.iter())
            {
                let zt = *e * dot(g, now_u);
                let zh = s.alpha * zt + one_minus * *zr;
                let next = clip(zh + *yr * s.inv_rho, *ur);
                *yr += s.rho * (zh - next);
                *zr = next;
                let w = s.rho * *zr - *yr;
                axpy(g, *e * w, next_u);
            }
        }
    }
}

/// `min(v, u)`, `v` when equal (the hard rows' proximal map).
#[inline(always)]
fn clip<T: Scalar>(v: T, u: T) -> T {
    if v <= u {
        v
    } else {
        u
    }
}
