//! Algebraic Riccati equations and zero-order-hold discretisation, the numerical core of the
//! LQR designs in [`crate::lqr`].
//!
//! They are written here rather than taken from a crate because the designs this bench needs
//! are badly scaled (the `Q2R2` closed loop has poles from −0.3 to −36 000 rad/s, its
//! Hamiltonian entries span nine decades), and a solver that is not checked on exactly those
//! cases gives gains that are quietly wrong in the fifth digit. Every solution is therefore
//! computed by a globally convergent method and then polished by Newton's method on the
//! residual itself:
//!
//! - [`care`]: `AᵀX + XA − XGX + Q = 0`, `G = B R⁻¹ Bᵀ`. The stable invariant subspace of the
//!   Hamiltonian `H = [[A, −G], [−Q, −Aᵀ]]` from the matrix sign function (Newton iteration
//!   with determinant scaling), then Newton–Kleinman refinement in correction form: each step
//!   solves the Lyapunov equation `AcᵀΔ + ΔAc = −res(X)` with `Ac = A − GX`.
//! - [`dare`]: `X = AᵀXA − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q`, by the structure-preserving doubling
//!   algorithm (SDA), then Newton (Hewer) refinement: each step solves the Stein equation
//!   `Δ − AcᵀΔAc = res(X)` with `Ac = A − BK`.
//! - [`expm`]: the matrix exponential by scaling and squaring with a degree-13 Padé
//!   approximant (Higham 2005), and [`zoh`], the zero-order-hold discretisation through the
//!   exponential of the augmented matrix `[[A, B], [0, 0]] dt`.
//!
//! The Lyapunov and Stein equations are solved through their Kronecker form (an `n² × n²`
//! LU), which is exact and simple and costs nothing for the 2- and 4-state models here; it
//! would be the wrong tool beyond a few dozen states.
//!
//! Relative residuals ([`care_relative_residual`], [`dare_relative_residual`]) are the
//! Frobenius norm of the residual divided by the sum of the Frobenius norms of the terms
//! that make it up, so `1e-12` means the equation holds to twelve digits of its largest term.

use nalgebra::{Complex, DMatrix};

/// A dense real matrix.
pub type Mat = DMatrix<f64>;

/// A Riccati problem that has no (stabilising) solution, or inputs that do not form one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct RiccatiError(String);

impl RiccatiError {
    fn new(message: impl Into<String>) -> Self {
        Self(message.into())
    }
}

/// Iteration limits: the sign iteration converges quadratically after its scaled phase (a
/// few dozen steps even for eigenvalue spreads of 1e9); SDA needs about log2 of the slowest
/// closed-loop pole's time constant in samples; Newton needs two or three steps from there.
const MAX_SIGN_ITERATIONS: usize = 200;
const MAX_SDA_ITERATIONS: usize = 200;
const MAX_NEWTON_ITERATIONS: usize = 30;

/// A returned solution's relative residual must be at least this small.
const ACCEPT_RELATIVE_RESIDUAL: f64 = 1e-8;

/// The eigenvalues of a square real matrix (nalgebra's Schur iteration, which would not
/// terminate on a non-finite matrix, hence the check).
pub fn eigenvalues(m: &Mat) -> Result<Vec<Complex<f64>>, RiccatiError> {
    if m.nrows() != m.ncols() {
        return Err(RiccatiError::new(format!(
            "eigenvalues of a {}x{} matrix; give a square matrix",
            m.nrows(),
            m.ncols()
        )));
    }
    if !all_finite(m) {
        return Err(RiccatiError::new(
            "eigenvalues of a matrix with a non-finite entry; give finite numbers",
        ));
    }
    Ok(m.complex_eigenvalues().iter().copied().collect())
}

fn sym(x: &Mat) -> Mat {
    (x + x.transpose()) * 0.5
}

fn all_finite(m: &Mat) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Checks the shapes and values of `(A, B, Q, R)`; returns `G = B R⁻¹ Bᵀ` and the
/// symmetrised `Q` and `R`.
fn prepare(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<Prepared, RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    if n == 0 || a.ncols() != n {
        return Err(RiccatiError::new(format!(
            "a is {}x{}; give a non-empty square matrix",
            a.nrows(),
            a.ncols()
        )));
    }
    if b.nrows() != n || m == 0 {
        return Err(RiccatiError::new(format!(
            "b is {}x{}; give a matrix with {n} rows (one per state) and at least one column",
            b.nrows(),
            b.ncols()
        )));
    }
    if q.shape() != (n, n) {
        return Err(RiccatiError::new(format!(
            "q is {}x{}; give a {n}x{n} matrix (one row and column per state)",
            q.nrows(),
            q.ncols()
        )));
    }
    if r.shape() != (m, m) {
        return Err(RiccatiError::new(format!(
            "r is {}x{}; give a {m}x{m} matrix (one row and column per input)",
            r.nrows(),
            r.ncols()
        )));
    }
    for (name, x) in [("a", a), ("b", b), ("q", q), ("r", r)] {
        if !all_finite(x) {
            return Err(RiccatiError::new(format!(
                "{name} has a non-finite entry; give finite numbers"
            )));
        }
    }
    for (name, x) in [("q", q), ("r", r)] {
        let asym = (x - x.transpose()).norm();
        if asym > 1e-12 * x.norm() {
            return Err(RiccatiError::new(format!(
                "{name} is not symmetric (|{name} - {name}ᵀ| = {asym:e}); give a symmetric weight"
            )));
        }
    }
    let q = sym(q);
    let r = sym(r);
    let chol = r.clone().cholesky().ok_or_else(|| {
        RiccatiError::new("r is not positive definite; give an input weight r > 0")
    })?;
    let g = sym(&(b * chol.solve(&b.transpose())));
    Ok(Prepared { q, r, g })
}

struct Prepared {
    q: Mat,
    r: Mat,
    g: Mat,
}

// ---------------------------------------------------------------------------------------
// Continuous: CARE
// ---------------------------------------------------------------------------------------

/// `AᵀX + XA − XGX + Q` with `G = B R⁻¹ Bᵀ` given.
fn care_residual_g(a: &Mat, g: &Mat, q: &Mat, x: &Mat) -> Mat {
    let atx = a.transpose() * x;
    let res = &atx + atx.transpose() - x * g * x + q;
    sym(&res)
}

/// The CARE residual `AᵀX + XA − X B R⁻¹ Bᵀ X + Q` (zero at a solution).
pub fn care_residual(a: &Mat, b: &Mat, q: &Mat, r: &Mat, x: &Mat) -> Result<Mat, RiccatiError> {
    let p = prepare(a, b, q, r)?;
    Ok(care_residual_g(a, &p.g, &p.q, x))
}

fn care_relative_g(a: &Mat, g: &Mat, q: &Mat, x: &Mat) -> f64 {
    let res = care_residual_g(a, g, q, x).norm();
    let scale = q.norm() + 2.0 * (a.transpose() * x).norm() + (x * g * x).norm();
    if scale > 0.0 {
        res / scale
    } else {
        res
    }
}

/// `‖AᵀX + XA − XGX + Q‖_F / (‖Q‖_F + 2‖AᵀX‖_F + ‖XGX‖_F)`, `G = B R⁻¹ Bᵀ`.
pub fn care_relative_residual(
    a: &Mat,
    b: &Mat,
    q: &Mat,
    r: &Mat,
    x: &Mat,
) -> Result<f64, RiccatiError> {
    let p = prepare(a, b, q, r)?;
    Ok(care_relative_g(a, &p.g, &p.q, x))
}

/// The stabilising solution `X` of `AᵀX + XA − X B R⁻¹ Bᵀ X + Q = 0`: symmetric, positive
/// semi-definite, with `A − B R⁻¹ Bᵀ X` Hurwitz. Fails when none exists (`(A, B)` not
/// stabilisable, or a mode on the imaginary axis that `Q` does not see).
pub fn care(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<Mat, RiccatiError> {
    let p = prepare(a, b, q, r)?;
    let n = a.nrows();
    let mut h = Mat::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-&p.g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-&p.q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let w = matrix_sign(&h)?;
    // The stable subspace is the null space of W + I; with it spanned by [I; X]:
    // [W12; W22 + I] X = −[W11 + I; W21].
    let eye = Mat::identity(n, n);
    let mut lhs = Mat::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&w.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(w.view((n, n), (n, n)) + &eye));
    let mut rhs = Mat::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(w.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-w.view((n, 0), (n, n))));
    let x0 = lhs
        .svd(true, true)
        .solve(&rhs, 1e-14)
        .map_err(|e| RiccatiError::new(format!("care: subspace solve failed: {e}")))?;
    let x = refine_care(a, &p.g, &p.q, sym(&x0));
    if !all_finite(&x) {
        return Err(RiccatiError::new(
            "care: no stabilising solution (the iteration diverged); check that (a, b) is \
             stabilisable and q sees every unstable or marginal mode",
        ));
    }
    let closed = a - &p.g * &x;
    let worst = eigenvalues(&closed)?
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    if worst.partial_cmp(&0.0) != Some(std::cmp::Ordering::Less) {
        return Err(RiccatiError::new(format!(
            "care: no stabilising solution (closed-loop pole with real part {worst:e} >= 0); \
             check that (a, b) is stabilisable and q sees every marginal mode"
        )));
    }
    let rel = care_relative_g(a, &p.g, &p.q, &x);
    if rel.partial_cmp(&ACCEPT_RELATIVE_RESIDUAL) != Some(std::cmp::Ordering::Less) {
        return Err(RiccatiError::new(format!(
            "care: solution not accurate (relative residual {rel:e}); the problem is too \
             badly conditioned, rescale q and r"
        )));
    }
    Ok(x)
}

/// sign(H) by the scaled Newton iteration `Z ← (μZ + (μZ)⁻¹) / 2`, `μ = |det Z|^(−1/N)`.
fn matrix_sign(h: &Mat) -> Result<Mat, RiccatiError> {
    let dim = h.nrows();
    let mut z = h.clone();
    let mut scaling = true;
    let mut last_change = f64::INFINITY;
    for _ in 0..MAX_SIGN_ITERATIONS {
        let lu = z.clone().lu();
        let log_det: f64 = lu.u().diagonal().iter().map(|d| d.abs().ln()).sum();
        let inverse = lu
            .try_inverse()
            .filter(|m| all_finite(m) && log_det.is_finite());
        let Some(inverse) = inverse else {
            return Err(RiccatiError::new(
                "care: the hamiltonian has an eigenvalue on the imaginary axis, so there is \
                 no stabilising solution; check that (a, b) is stabilisable and q sees every \
                 marginal mode",
            ));
        };
        let mu = if scaling {
            (-log_det / dim as f64).exp()
        } else {
            1.0
        };
        let next = (&z * mu + inverse / mu) * 0.5;
        let change = (&next - &z).norm() / next.norm();
        z = next;
        if change < 1e-2 {
            scaling = false;
        }
        // Quadratic convergence: stop at round-off, or when the change stops shrinking
        // there (Newton refinement removes what is left).
        if change <= 1e-14 || (change < 1e-9 && change >= last_change) {
            return Ok(z);
        }
        last_change = change;
    }
    Err(RiccatiError::new(
        "care: the sign iteration did not converge; the hamiltonian has eigenvalues too \
         close to the imaginary axis (is there a marginal mode q does not see?)",
    ))
}

/// Newton–Kleinman in correction form from `x0`; keeps the best iterate by residual.
fn refine_care(a: &Mat, g: &Mat, q: &Mat, x0: Mat) -> Mat {
    let mut x = x0;
    let mut res = care_residual_g(a, g, q, &x);
    let mut res_norm = res.norm();
    for _ in 0..MAX_NEWTON_ITERATIONS {
        if res_norm == 0.0 || !res_norm.is_finite() {
            break;
        }
        let closed = a - g * &x;
        let Some(delta) = lyapunov(&closed, &res) else {
            break;
        };
        let candidate = sym(&(&x + delta));
        let cand_res = care_residual_g(a, g, q, &candidate);
        let cand_norm = cand_res.norm();
        if cand_norm.partial_cmp(&res_norm) != Some(std::cmp::Ordering::Less) {
            break;
        }
        x = candidate;
        res = cand_res;
        res_norm = cand_norm;
    }
    x
}

/// Solves `AᵀX + XA + C = 0` through `(I ⊗ Aᵀ + Aᵀ ⊗ I) vec X = −vec C`.
pub fn lyapunov(a: &Mat, c: &Mat) -> Option<Mat> {
    let n = a.nrows();
    let at = a.transpose();
    let eye = Mat::identity(n, n);
    let op = eye.kronecker(&at) + at.kronecker(&eye);
    let rhs = Mat::from_column_slice(n * n, 1, (-c).as_slice());
    let v = op.lu().solve(&rhs)?;
    let x = Mat::from_column_slice(n, n, v.as_slice());
    all_finite(&x).then(|| sym(&x))
}

// ---------------------------------------------------------------------------------------
// Discrete: DARE
// ---------------------------------------------------------------------------------------

/// The parts of the DARE residual at `x`: `(residual, K, terms' norm sum)`.
fn dare_parts(a: &Mat, b: &Mat, q: &Mat, r: &Mat, x: &Mat) -> Option<(Mat, Mat, f64)> {
    let btx = b.transpose() * x;
    let rd = r + &btx * b;
    let btxa = &btx * a;
    let k = rd.cholesky()?.solve(&btxa);
    let atxa = a.transpose() * x * a;
    let correction = btxa.transpose() * &k;
    let res = sym(&(&atxa - x - &correction + q));
    let scale = x.norm() + atxa.norm() + correction.norm() + q.norm();
    Some((res, k, scale))
}

/// The DARE residual `AᵀXA − X − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q` (zero at a solution).
pub fn dare_residual(a: &Mat, b: &Mat, q: &Mat, r: &Mat, x: &Mat) -> Result<Mat, RiccatiError> {
    let p = prepare(a, b, q, r)?;
    dare_parts(a, b, &p.q, &p.r, x)
        .map(|(res, _, _)| res)
        .ok_or_else(|| RiccatiError::new("dare: r + bᵀxb is not positive definite"))
}

/// `‖residual‖_F / (‖X‖_F + ‖AᵀXA‖_F + ‖AᵀXB (R + BᵀXB)⁻¹ BᵀXA‖_F + ‖Q‖_F)`.
pub fn dare_relative_residual(
    a: &Mat,
    b: &Mat,
    q: &Mat,
    r: &Mat,
    x: &Mat,
) -> Result<f64, RiccatiError> {
    let p = prepare(a, b, q, r)?;
    let (res, _, scale) = dare_parts(a, b, &p.q, &p.r, x)
        .ok_or_else(|| RiccatiError::new("dare: r + bᵀxb is not positive definite"))?;
    Ok(if scale > 0.0 {
        res.norm() / scale
    } else {
        res.norm()
    })
}

/// The stabilising solution `X` of `X = AᵀXA − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q`, with all
/// eigenvalues of `A − BK`, `K = (R + BᵀXB)⁻¹ BᵀXA`, inside the unit circle.
pub fn dare(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<Mat, RiccatiError> {
    let p = prepare(a, b, q, r)?;
    let n = a.nrows();
    let eye = Mat::identity(n, n);
    let (mut ak, mut gk, mut hk) = (a.clone(), p.g.clone(), p.q.clone());
    let mut converged = false;
    for _ in 0..MAX_SDA_ITERATIONS {
        let lu = (&eye + &gk * &hk).lu();
        let (Some(w_a), Some(w_g)) = (lu.solve(&ak), lu.solve(&gk)) else {
            return Err(RiccatiError::new(
                "dare: doubling broke down (singular i + g·h); check that (a, b) is \
                 stabilisable and q sees every mode on the unit circle",
            ));
        };
        let a_next = &ak * &w_a;
        let g_next = sym(&(&gk + &ak * w_g * ak.transpose()));
        let h_next = sym(&(&hk + ak.transpose() * &hk * &w_a));
        let change = (&h_next - &hk).norm() / h_next.norm().max(f64::MIN_POSITIVE);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if !(all_finite(&hk) && all_finite(&ak)) {
            break;
        }
        if change <= 1e-15 || ak.norm() <= 1e-300 {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(RiccatiError::new(
            "dare: no stabilising solution (doubling did not converge); check that (a, b) is \
             stabilisable and q sees every mode on the unit circle",
        ));
    }
    let x = refine_dare(a, b, &p.q, &p.r, hk);
    let (_, k, _) = dare_parts(a, b, &p.q, &p.r, &x)
        .ok_or_else(|| RiccatiError::new("dare: r + bᵀxb is not positive definite"))?;
    let worst = eigenvalues(&(a - b * k))?
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    if worst.partial_cmp(&1.0) != Some(std::cmp::Ordering::Less) {
        return Err(RiccatiError::new(format!(
            "dare: no stabilising solution (closed-loop pole of magnitude {worst}); check \
             that (a, b) is stabilisable and q sees every mode on the unit circle"
        )));
    }
    let rel = dare_relative_residual(a, b, &p.q, &p.r, &x)?;
    if rel.partial_cmp(&ACCEPT_RELATIVE_RESIDUAL) != Some(std::cmp::Ordering::Less) {
        return Err(RiccatiError::new(format!(
            "dare: solution not accurate (relative residual {rel:e}); the problem is too \
             badly conditioned, rescale q and r"
        )));
    }
    Ok(x)
}

/// Newton (Hewer) in correction form from `x0`; keeps the best iterate by residual.
fn refine_dare(a: &Mat, b: &Mat, q: &Mat, r: &Mat, x0: Mat) -> Mat {
    let Some((mut res, mut k, _)) = dare_parts(a, b, q, r, &x0) else {
        return x0;
    };
    let mut x = x0;
    let mut res_norm = res.norm();
    for _ in 0..MAX_NEWTON_ITERATIONS {
        if res_norm == 0.0 || !res_norm.is_finite() {
            break;
        }
        let closed = a - b * &k;
        let Some(delta) = stein(&closed, &res) else {
            break;
        };
        let candidate = sym(&(&x + delta));
        let Some((cand_res, cand_k, _)) = dare_parts(a, b, q, r, &candidate) else {
            break;
        };
        let cand_norm = cand_res.norm();
        if cand_norm.partial_cmp(&res_norm) != Some(std::cmp::Ordering::Less) {
            break;
        }
        x = candidate;
        res = cand_res;
        k = cand_k;
        res_norm = cand_norm;
    }
    x
}

/// Solves `X − AᵀXA = C` through `(I − Aᵀ ⊗ Aᵀ) vec X = vec C`.
pub fn stein(a: &Mat, c: &Mat) -> Option<Mat> {
    let n = a.nrows();
    let at = a.transpose();
    let op = Mat::identity(n * n, n * n) - at.kronecker(&at);
    let rhs = Mat::from_column_slice(n * n, 1, c.as_slice());
    let v = op.lu().solve(&rhs)?;
    let x = Mat::from_column_slice(n, n, v.as_slice());
    all_finite(&x).then(|| sym(&x))
}

// ---------------------------------------------------------------------------------------
// Matrix exponential and ZOH
// ---------------------------------------------------------------------------------------

/// Padé degree and the largest 1-norm for which it reaches double precision (Higham 2005).
const PADE_DEGREE: usize = 13;
const PADE_THETA: f64 = 5.371_920_351_148_152;

/// Coefficients `c_j = (2m − j)! m! / ((2m)! j! (m − j)!)` of the diagonal `[m/m]` Padé
/// approximant of `eˣ`, by their ratio recurrence (no factorials, no overflow).
fn pade_coefficients() -> [f64; PADE_DEGREE + 1] {
    let m = PADE_DEGREE as f64;
    let mut c = [1.0; PADE_DEGREE + 1];
    for j in 1..=PADE_DEGREE {
        let jf = j as f64;
        c[j] = c[j - 1] * (m - jf + 1.0) / (jf * (2.0 * m - jf + 1.0));
    }
    c
}

fn norm_1(a: &Mat) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// `e^A` by scaling and squaring with the `[13/13]` Padé approximant.
pub fn expm(a: &Mat) -> Result<Mat, RiccatiError> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(RiccatiError::new(format!(
            "expm of a {}x{} matrix; give a square matrix",
            a.nrows(),
            a.ncols()
        )));
    }
    if !all_finite(a) {
        return Err(RiccatiError::new(
            "expm of a matrix with a non-finite entry; give finite numbers",
        ));
    }
    let norm = norm_1(a);
    let squarings = if norm > PADE_THETA {
        (norm / PADE_THETA).log2().ceil() as i32
    } else {
        0
    };
    if squarings > 1000 {
        return Err(RiccatiError::new(format!(
            "expm of a matrix with 1-norm {norm:e}; the exponential overflows, give a \
             smaller matrix (shorter dt)"
        )));
    }
    let s = a * 2f64.powi(-squarings);
    let c = pade_coefficients();
    let eye = Mat::identity(n, n);
    let s2 = &s * &s;
    let s4 = &s2 * &s2;
    let s6 = &s4 * &s2;
    let u_inner = &s6 * (&s6 * c[13] + &s4 * c[11] + &s2 * c[9])
        + &s6 * c[7]
        + &s4 * c[5]
        + &s2 * c[3]
        + &eye * c[1];
    let u = &s * u_inner;
    let v = &s6 * (&s6 * c[12] + &s4 * c[10] + &s2 * c[8])
        + &s6 * c[6]
        + &s4 * c[4]
        + &s2 * c[2]
        + &eye * c[0];
    let mut e = (&v - &u)
        .lu()
        .solve(&(&v + &u))
        .ok_or_else(|| RiccatiError::new("expm: singular padé denominator"))?;
    for _ in 0..squarings {
        e = &e * &e;
    }
    if !all_finite(&e) {
        return Err(RiccatiError::new(
            "expm overflowed; give a smaller matrix (shorter dt)",
        ));
    }
    Ok(e)
}

/// Zero-order-hold discretisation of `ẋ = Ax + Bu` with sample time `dt_secs`:
/// `Ad = e^{A dt}`, `Bd = ∫₀^dt e^{Aτ} dτ B`, both read off `exp([[A, B], [0, 0]] dt)`.
pub fn zoh(a: &Mat, b: &Mat, dt_secs: f64) -> Result<(Mat, Mat), RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    if a.ncols() != n || b.nrows() != n {
        return Err(RiccatiError::new(format!(
            "zoh of a {}x{} a and a {}x{} b; give a square a and a b with as many rows",
            a.nrows(),
            a.ncols(),
            b.nrows(),
            b.ncols()
        )));
    }
    if !(dt_secs.is_finite() && dt_secs > 0.0) {
        return Err(RiccatiError::new(format!(
            "zoh with dt_secs = {dt_secs}; give a finite sample time > 0"
        )));
    }
    let mut aug = Mat::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * dt_secs));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * dt_secs));
    let e = expm(&aug)?;
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lqr::{plant_matrices, StateModel};
    use balance_types::RobotModel;

    fn m(rows: &[&[f64]]) -> Mat {
        Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
    }

    fn diag(d: &[f64]) -> Mat {
        Mat::from_diagonal(&nalgebra::DVector::from_column_slice(d))
    }

    fn rel_diff(a: &Mat, b: &Mat) -> f64 {
        (a - b).norm() / b.norm()
    }

    fn pitch() -> (Mat, Mat) {
        plant_matrices(&RobotModel::default(), StateModel::Pitch)
    }

    fn full() -> (Mat, Mat) {
        plant_matrices(&RobotModel::default(), StateModel::Full)
    }

    #[test]
    fn expm_known_cases() {
        let (t, e) = (10.0_f64, std::f64::consts::E);
        // (name, A, e^A)
        let cases: Vec<(&str, Mat, Mat)> = vec![
            ("zero", Mat::zeros(3, 3), Mat::identity(3, 3)),
            ("diagonal", diag(&[1.0, -2.0]), diag(&[e, (-2.0_f64).exp()])),
            (
                "nilpotent",
                m(&[&[0.0, 1.0], &[0.0, 0.0]]),
                m(&[&[1.0, 1.0], &[0.0, 1.0]]),
            ),
            (
                "rotation, needs squaring",
                m(&[&[0.0, t], &[-t, 0.0]]),
                m(&[&[t.cos(), t.sin()], &[-t.sin(), t.cos()]]),
            ),
            (
                "triangular, stiff, needs squaring",
                m(&[&[3.0, 40.0], &[0.0, 2.5]]),
                m(&[
                    &[3f64.exp(), 40.0 * (3f64.exp() - 2.5f64.exp()) / 0.5],
                    &[0.0, 2.5f64.exp()],
                ]),
            ),
            (
                "triangular, decaying",
                m(&[&[-49.0, 7.0], &[0.0, -64.0]]),
                m(&[
                    &[
                        (-49f64).exp(),
                        7.0 * ((-49f64).exp() - (-64f64).exp()) / 15.0,
                    ],
                    &[0.0, (-64f64).exp()],
                ]),
            ),
        ];
        for (name, a, want) in cases {
            let got = expm(&a).unwrap();
            let err = (&got - &want).norm() / want.norm();
            assert!(err < 1e-13, "{name}: relative error {err:e}\n{got}\n{want}");
        }
        assert!(expm(&m(&[&[f64::NAN]])).is_err());
        assert!(expm(&Mat::zeros(2, 3)).is_err());
    }

    /// ZOH against python-control's `c2d(sys, dt, 'zoh')` (scripts/reference_values.py).
    #[test]
    fn zoh_matches_python_control() {
        // (name, model, dt, Ad rows, Bd)
        type Case = (&'static str, (Mat, Mat), f64, Vec<Vec<f64>>, Vec<f64>);
        let cases: Vec<Case> = vec![
            (
                "pitch 1 kHz",
                pitch(),
                1e-3,
                vec![
                    vec![1.000060727347768, 0.001000020242367306],
                    vec![0.12145592479112939, 1.000060727347768],
                ],
                vec![-5.762198381608532e-06, -0.011524513402808767],
            ),
            (
                "pitch 10 kHz",
                pitch(),
                1e-4,
                vec![
                    vec![1.0000006072673928, 0.00010000002024224562],
                    vec![0.01214534908703632, 1.0000006072673928],
                ],
                vec![-5.76214064524204e-08, -0.0011524282456870647],
            ),
            (
                "full 1 kHz",
                full(),
                1e-3,
                vec![
                    vec![
                        1.0,
                        0.000999151463845555,
                        -8.86070249865353e-06,
                        -2.953973427465639e-09,
                    ],
                    vec![
                        0.0,
                        0.998303396772508,
                        -0.017716570556281824,
                        -8.860702498653528e-06,
                    ],
                    vec![
                        0.0,
                        3.7433099077894142e-06,
                        1.0000607052200623,
                        0.0010000202368349322,
                    ],
                    vec![
                        0.0,
                        0.007484577448058745,
                        0.12138955052770445,
                        1.0000607052200623,
                    ],
                ],
                vec![
                    1.3054402376076311e-06,
                    0.002610158811526064,
                    -5.758938319676022e-06,
                    -0.011514734535474991,
                ],
            ),
        ];
        for (name, (a, b), dt, ad_want, bd_want) in cases {
            let (ad, bd) = zoh(&a, &b, dt).unwrap();
            let n = a.nrows();
            let ad_want = Mat::from_fn(n, n, |i, j| ad_want[i][j]);
            let bd_want = Mat::from_column_slice(n, 1, &bd_want);
            // Entry-wise, relative to each entry (the tiny ones too).
            for (got, want) in ad.iter().zip(ad_want.iter()) {
                assert!(
                    (got - want).abs() <= 1e-12 * want.abs().max(1e-300),
                    "{name}: Ad {got} vs {want}"
                );
            }
            for (got, want) in bd.iter().zip(bd_want.iter()) {
                assert!(
                    (got - want).abs() <= 1e-12 * want.abs(),
                    "{name}: Bd {got} vs {want}"
                );
            }
        }
        assert!(zoh(&pitch().0, &pitch().1, 0.0).is_err());
    }

    #[test]
    fn care_textbook_cases() {
        let s3 = 3f64.sqrt();
        // Double integrator, Q = I, R = 1: X = [[√3, 1], [1, √3]].
        let x = care(
            &m(&[&[0.0, 1.0], &[0.0, 0.0]]),
            &m(&[&[0.0], &[1.0]]),
            &Mat::identity(2, 2),
            &Mat::identity(1, 1),
        )
        .unwrap();
        assert!(rel_diff(&x, &m(&[&[s3, 1.0], &[1.0, s3]])) < 1e-14, "{x}");
        // Scalar: 2aX − X²b²/r + q = 0 ⇒ X = r (a + √(a² + b² q / r)) / b².
        for (a, b, q, r) in [
            (1.0_f64, 1.0, 1.0, 1.0),
            (-3.0, 0.5, 2.0, 1e-4),
            (121.0, -11.5, 0.0, 1e-3),
        ] {
            let want = r * (a + (a * a + b * b * q / r).sqrt()) / (b * b);
            let x = care(&m(&[&[a]]), &m(&[&[b]]), &m(&[&[q]]), &m(&[&[r]])).unwrap();
            assert!(
                (x[(0, 0)] - want).abs() <= 1e-13 * want,
                "a={a}: {x} vs {want}"
            );
        }
    }

    #[test]
    fn dare_textbook_cases() {
        // a = b = q = r = 1: X²/(1 + X) = 1 ⇒ X = the golden ratio.
        let golden = (1.0 + 5f64.sqrt()) / 2.0;
        let one = Mat::identity(1, 1);
        let x = dare(&one, &one, &one, &one).unwrap();
        assert!((x[(0, 0)] - golden).abs() < 1e-15, "{x}");
        // Scalar general: X = a²X r/(r + b²X) + q ⇒ b²X² + (r − a²r − q b²)X − q r = 0.
        for (a, b, q, r) in [
            (1.2_f64, 0.3, 1.0, 0.5),
            (0.5, 2.0, 3.0, 1e-3),
            (1.0001, 1e-3, 10.0, 1e-3),
        ] {
            let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
            let want = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
            let x = dare(&m(&[&[a]]), &m(&[&[b]]), &m(&[&[q]]), &m(&[&[r]])).unwrap();
            assert!(
                (x[(0, 0)] - want).abs() <= 1e-11 * want,
                "a={a}: {x} vs {want}"
            );
        }
    }

    /// The presets' Riccati solutions against python-control (scripts/reference_values.py),
    /// and their relative residuals.
    #[test]
    fn riccati_presets_match_python_control() {
        // (name, continuous?, (A, B) continuous, dt for discrete, Q diagonal, R, X rows)
        type Case = (
            &'static str,
            bool,
            (Mat, Mat),
            f64,
            Vec<f64>,
            f64,
            Vec<Vec<f64>>,
        );
        let cases: Vec<Case> = vec![
            (
                "Q1R1 continuous",
                true,
                pitch(),
                0.0,
                vec![10.0, 100.0],
                0.001,
                vec![
                    vec![31.800972037823033, 0.00963988461287429],
                    vec![0.00963988461287429, 0.027442776913946976],
                ],
            ),
            (
                "Q2R2 continuous",
                true,
                pitch(),
                0.0,
                vec![100.0, 1000.0],
                0.0001,
                vec![
                    vec![316.2481002803193, 0.008769263172991286],
                    vec![0.008769263172991286, 0.027440372473063756],
                ],
            ),
            (
                "full continuous",
                true,
                full(),
                0.0,
                vec![100.0, 10.0, 100.0, 1.0],
                0.1,
                vec![
                    vec![
                        74.47282668301548,
                        22.709884570792212,
                        33.6025893500767,
                        5.422312668698127,
                    ],
                    vec![
                        22.709884570792212,
                        13.413956328351823,
                        19.602485458989726,
                        3.250690809757355,
                    ],
                    vec![
                        33.6025893500767,
                        19.602485458989726,
                        42.92810075553435,
                        5.145670055149365,
                    ],
                    vec![
                        5.422312668698127,
                        3.250690809757355,
                        5.145670055149365,
                        0.829077510172554,
                    ],
                ],
            ),
            (
                "Q1R1 discrete 1 kHz",
                false,
                pitch(),
                1e-3,
                vec![10.0, 100.0],
                0.001,
                vec![
                    vec![31809.28618293929, 19.05040026764146],
                    vec![19.05040026764146, 107.04573214541095],
                ],
            ),
            (
                "Q1R1 discrete 10 kHz",
                false,
                pitch(),
                1e-4,
                vec![10.0, 100.0],
                0.001,
                vec![
                    vec![318015.20939642837, 97.8355406750118],
                    vec![97.8355406750118, 328.946807241121],
                ],
            ),
            (
                "Q2R2 discrete 1 kHz",
                false,
                pitch(),
                1e-3,
                vec![100.0, 1000.0],
                0.0001,
                vec![
                    vec![316348.6375122978, 158.45206028906318],
                    vec![158.45206028906318, 1000.8317543777575],
                ],
            ),
            (
                "full discrete 1 kHz",
                false,
                full(),
                1e-3,
                vec![100.0, 10.0, 100.0, 1.0],
                0.1,
                vec![
                    vec![
                        74523.51465183632,
                        22710.384422974683,
                        33604.03360736652,
                        5422.513951774046,
                    ],
                    vec![
                        22710.384422974683,
                        13419.338693219152,
                        19603.584391478427,
                        3250.841809041538,
                    ],
                    vec![
                        33604.03360736652,
                        19603.584391478427,
                        42981.34275851734,
                        5146.109634224781,
                    ],
                    vec![
                        5422.513951774046,
                        3250.841809041538,
                        5146.109634224781,
                        829.6413055440593,
                    ],
                ],
            ),
        ];
        for (name, continuous, (a, b), dt, qd, r, x_want) in cases {
            let q = diag(&qd);
            let r = m(&[&[r]]);
            let n = a.nrows();
            let x_want = Mat::from_fn(n, n, |i, j| x_want[i][j]);
            let (x, rel, abs_rel) = if continuous {
                let x = care(&a, &b, &q, &r).unwrap();
                let rel = care_relative_residual(&a, &b, &q, &r, &x).unwrap();
                let abs = care_residual(&a, &b, &q, &r, &x).unwrap().norm() / x.norm();
                (x, rel, abs)
            } else {
                let (ad, bd) = zoh(&a, &b, dt).unwrap();
                let x = dare(&ad, &bd, &q, &r).unwrap();
                let rel = dare_relative_residual(&ad, &bd, &q, &r, &x).unwrap();
                let abs = dare_residual(&ad, &bd, &q, &r, &x).unwrap().norm() / x.norm();
                (x, rel, abs)
            };
            let diff = rel_diff(&x, &x_want);
            println!("{name}: relative residual {rel:.2e}, |res|/|X| {abs_rel:.2e}, vs python {diff:.2e}");
            assert!(rel <= 1e-12, "{name}: relative residual {rel:e}");
            assert!(abs_rel <= 1e-9, "{name}: |res|/|X| {abs_rel:e}");
            assert!(
                diff <= 1e-6,
                "{name}: X differs from python-control by {diff:e}\n{x}"
            );
        }
    }

    #[test]
    fn no_stabilising_solution_is_an_error() {
        let one = m(&[&[1.0]]);
        let zero = m(&[&[0.0]]);
        // (name, result) — unstable mode the input cannot reach.
        let a2 = m(&[&[1.0, 0.0], &[0.0, -1.0]]);
        let b2 = m(&[&[0.0], &[1.0]]);
        let cases: Vec<(&str, Result<Mat, RiccatiError>)> = vec![
            ("care unstabilisable scalar", care(&one, &zero, &one, &one)),
            (
                "care unstabilisable 2x2",
                care(&a2, &b2, &Mat::identity(2, 2), &one),
            ),
            (
                "dare unstabilisable",
                dare(&m(&[&[2.0]]), &zero, &one, &one),
            ),
            // Integrator that Q does not see: eigenvalue on the imaginary axis.
            (
                "care marginal unobserved",
                care(
                    &m(&[&[0.0, 1.0], &[0.0, 0.0]]),
                    &m(&[&[0.0], &[1.0]]),
                    &diag(&[0.0, 1.0]),
                    &one,
                ),
            ),
            ("care r = 0", care(&one, &one, &one, &zero)),
            ("dare r < 0", dare(&one, &one, &one, &m(&[&[-1.0]]))),
            ("care nan", care(&m(&[&[f64::NAN]]), &one, &one, &one)),
            ("care shapes", care(&a2, &one, &one, &one)),
        ];
        for (name, result) in cases {
            let err = result.expect_err(name);
            let text = err.to_string();
            assert!(
                text.chars().next().is_some_and(|c| c.is_lowercase()),
                "{name}: {text}"
            );
        }
    }
}
