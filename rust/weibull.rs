//! Eq. (1) of the paper, `Ps = exp(−(d/d0)² (σ/σ0)^m / (C−2)^a)`, in log space: the leaf of
//! the model, used by every sampler. It knows nothing of the tree.

use crate::error::{Error, Result};

/// Parameters of eq. (1): `Ps = exp(−(d/d0)² (σ/σ0)^m / (C−2)^a)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weibull {
    /// Weibull modulus `m`, in (0, 1000].
    pub m: f64,
    /// Co-ordination exponent `a` (α of eq. (5)), in [0, 100].
    pub a: f64,
    /// Tensile strength `σ0` of the initial triangles (the paper sets it to 1), in
    /// [1e−300, 1e300].
    pub sigma0: f64,
    /// The least co-ordination of the model, one more than the dimension: 3 for the paper's
    /// triangles (eq. (1)'s `C − 2`), 4 for tetrahedra, whose eq. (1) is
    /// `Ps = exp(−(V/V0)(σ/σ0)^m / (C − 3)^a)` with `V/V0 = 2^−r`, the same size term as the
    /// plane's `(d/d0)² = 2^−r` ([`Weibull::in_dimension`]).
    pub least: u32,
}

pub const M_RANGE: (f64, f64) = (0.0, 1000.0);
pub const A_RANGE: (f64, f64) = (0.0, 100.0);
pub const SIGMA_RANGE: (f64, f64) = (1e-300, 1e300);

fn invalid(name: &'static str, allowed: &str, got: f64) -> Error {
    Error::parameter(name, allowed, got)
}

/// A stress (σ or σ0) in [1e−300, 1e300].
pub fn check_stress(name: &'static str, s: f64) -> Result<()> {
    if s.is_finite() && (SIGMA_RANGE.0..=SIGMA_RANGE.1).contains(&s) {
        Ok(())
    } else {
        Err(invalid(name, "a finite number in [1e-300, 1e300]", s))
    }
}

impl Weibull {
    pub fn new(m: f64, a: f64, sigma0: f64) -> Result<Weibull> {
        if !(m.is_finite() && m > M_RANGE.0 && m <= M_RANGE.1) {
            return Err(invalid("m", "a finite number in (0, 1000]", m));
        }
        if !(a.is_finite() && (A_RANGE.0..=A_RANGE.1).contains(&a)) {
            return Err(invalid("a", "a finite number in [0, 100]", a));
        }
        check_stress("sigma0", sigma0)?;
        Ok(Weibull {
            m,
            a,
            sigma0,
            least: 3,
        })
    }

    /// Eq. (1) for grains of `dimension` 2 (triangles, the paper's) or 3 (tetrahedra: four
    /// faces, so `C − 3 = 1` at the least co-ordination, as `C − 2` is in the plane).
    pub fn in_dimension(self, dimension: u8) -> Weibull {
        Weibull {
            least: u32::from(dimension) + 1,
            ..self
        }
    }

    /// `ln(C − (least − 1))`, the co-ordination's logarithm in eq. (1), `C` raised to the
    /// least co-ordination first (see [`Weibull::log_exponent`]).
    #[inline]
    pub fn log_contacts(&self, c: u32) -> f64 {
        libm::log(f64::from(c.max(self.least) - (self.least - 1)))
    }

    /// `ln x` with `x = (d/d0)² (σ/σ0)^m / (C−2)^a` the exponent of eq. (1), for a triangle of
    /// size order `r` (`(d/d0)² = 2^−r`) and co-ordination `c ≥ 3`. Finite for the allowed
    /// ranges (|ln x| < 1.4·10^6 + r ln 2): the ratio σ/σ0 is formed in log space.
    ///
    /// Without voids every in-sample triangle has C ≥ 3 (three edges, each touching a
    /// neighbour or a side of the sample; the tests assert it). A triangle beside a void can
    /// have fewer contacts, where `(C − 2)^a` is 0 or undefined. Departure from the paper (which
    /// has no voids): eq. (1) takes `max(C, 3)`, so a grain with fewer than three contacts is
    /// loaded as one with the least co-ordination the paper considers (C = 3, a grain between
    /// platens, eq. (4)).
    pub fn log_exponent(&self, r: i64, c: u32, sigma: f64) -> f64 {
        let coordination_term = if self.a == 0.0 {
            0.0 // (C−2)^0 = 1 for every C, without forming 0 · ln(C−2)
        } else {
            self.a * self.log_contacts(c)
        };
        -(r as f64) * std::f64::consts::LN_2 + self.m * (libm::log(sigma) - libm::log(self.sigma0))
            - coordination_term
    }

    /// Survival probability `Ps` of eq. (1) as `ln Ps = −x` (≤ 0, possibly −∞ when `x`
    /// overflows, which is exact: Ps underflows to 0).
    pub fn log_survival(&self, r: i64, c: u32, sigma: f64) -> f64 {
        -libm::exp(self.log_exponent(r, c, sigma))
    }

    /// Fracture probability `1 − Ps = −expm1(−x)`, accurate for tiny `x` and exactly 1 when `x`
    /// overflows. Never NaN.
    pub fn fracture_probability(&self, r: i64, c: u32, sigma: f64) -> f64 {
        -libm::expm1(self.log_survival(r, c, sigma))
    }

    /// The stress at which an initial triangle (`d = d0`, `C = 3`) survives with probability
    /// `ps` (paper: `σ = (ln(1/0.98))^(1/m) = 0.458228` for m = 5 and σ0 = 1).
    pub fn initial_stress(&self, ps: f64) -> Result<f64> {
        if !(ps > 0.0 && ps < 1.0) {
            return Err(invalid("initial_survival", "a number in (0, 1)", ps));
        }
        // ln(1/ps) = −ln ps: as −ln_1p(ps − 1) near 1, where ps − 1 is exact and ln ps is not;
        // below 1/2 directly, where ps − 1 would round the smallest ps to −1 (ln 0).
        let x = if ps < 0.5 {
            -libm::log(ps)
        } else {
            -libm::log1p(ps - 1.0)
        };
        let sigma = self.sigma0 * libm::exp(libm::log(x) / self.m);
        if check_stress("initial stress", sigma).is_err() {
            return Err(Error::parameter(
                "initial_survival",
                format!(
                    "such that the first stress σ0 (ln(1/initial_survival))^(1/m) lies in \
                     [1e-300, 1e300] for m={}, sigma0={}",
                    self.m, self.sigma0
                ),
                format!("{ps} (first stress {sigma:e})"),
            ));
        }
        Ok(sigma)
    }
}
