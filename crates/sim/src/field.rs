//! The vector-field abstraction: `dy/dt = f(t, y)` on `[f64; N]`.

use core::convert::Infallible;

/// A right-hand side `f(t, y)` that may fail (for example a control law that
/// refuses a state outside its domain). An error stops the integration with
/// [`SimError::Field`](crate::SimError::Field).
///
/// Implemented for every closure `FnMut(f64, &[f64; N]) -> Result<[f64; N], E>`;
/// wrap an infallible closure `FnMut(f64, &[f64; N]) -> [f64; N]` with
/// [`infallible`].
pub trait VectorField<const N: usize> {
    /// Error reported by a failing evaluation.
    type Error;
    /// Evaluates `f(t, y)`.
    ///
    /// # Errors
    /// Whatever the field reports; the integrator stops at once.
    fn eval(&mut self, t: f64, y: &[f64; N]) -> Result<[f64; N], Self::Error>;

    /// The Jacobian `df/dy` and `df/dt` at `(t, y)`, if the field has one in
    /// closed form (an implicit stepper then uses it instead of `N + 1`
    /// finite-difference evaluations; see [`Stats`](crate::Stats)).
    /// The default, `None`, means "no analytic Jacobian": finite differences.
    ///
    /// # Errors
    /// `Some(Err(_))`: whatever the field reports; the integrator stops at once.
    fn jacobian(&mut self, _t: f64, _y: &[f64; N]) -> Option<Result<Jacobian<N>, Self::Error>> {
        None
    }
}

/// An analytic Jacobian of a field at one point (see [`VectorField::jacobian`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jacobian<const N: usize> {
    /// `dy[i][j] = d f_i / d y_j` (row-major).
    pub dy: [[f64; N]; N],
    /// `dt[i] = d f_i / d t`.
    pub dt: [f64; N],
}

impl<const N: usize> Jacobian<N> {
    /// The Jacobian of an autonomous field (`df/dt = 0`).
    pub fn autonomous(dy: [[f64; N]; N]) -> Self {
        Self { dy, dt: [0.0; N] }
    }
}

/// A field together with its analytic Jacobian: `eval` is `field`'s,
/// [`VectorField::jacobian`] is `jacobian`'s. Build it with [`with_jacobian`].
#[derive(Debug, Clone, Copy)]
pub struct WithJacobian<F, J> {
    /// The field.
    pub field: F,
    /// `(t, y) -> Result<Jacobian, E>`, with the field's error type.
    pub jacobian: J,
}

impl<const N: usize, F, J> VectorField<N> for WithJacobian<F, J>
where
    F: VectorField<N>,
    J: FnMut(f64, &[f64; N]) -> Result<Jacobian<N>, F::Error>,
{
    type Error = F::Error;
    fn eval(&mut self, t: f64, y: &[f64; N]) -> Result<[f64; N], F::Error> {
        self.field.eval(t, y)
    }
    fn jacobian(&mut self, t: f64, y: &[f64; N]) -> Option<Result<Jacobian<N>, F::Error>> {
        Some((self.jacobian)(t, y))
    }
}

/// Attaches an analytic Jacobian to a field.
///
/// ```
/// use nh3d_sim::{fallible, with_jacobian, Jacobian, VectorField};
/// use core::convert::Infallible;
/// let f = fallible(|_t, y: &[f64; 1]| Ok::<_, Infallible>([-3.0 * y[0]]));
/// let mut f = with_jacobian(f, |_t, _y: &[f64; 1]| Ok(Jacobian::autonomous([[-3.0]])));
/// assert_eq!(f.jacobian(0.0, &[1.0]), Some(Ok(Jacobian::autonomous([[-3.0]]))));
/// ```
pub fn with_jacobian<const N: usize, F, J>(field: F, jacobian: J) -> WithJacobian<F, J>
where
    F: VectorField<N>,
    J: FnMut(f64, &[f64; N]) -> Result<Jacobian<N>, F::Error>,
{
    WithJacobian { field, jacobian }
}

impl<const N: usize, F, E> VectorField<N> for F
where
    F: FnMut(f64, &[f64; N]) -> Result<[f64; N], E>,
{
    type Error = E;
    fn eval(&mut self, t: f64, y: &[f64; N]) -> Result<[f64; N], E> {
        self(t, y)
    }
}

/// Adapter that turns an infallible closure into a [`VectorField`] with
/// error type [`Infallible`]. Build it with [`infallible`].
#[derive(Debug, Clone, Copy)]
pub struct InfallibleField<F>(pub F);

impl<const N: usize, F> VectorField<N> for InfallibleField<F>
where
    F: FnMut(f64, &[f64; N]) -> [f64; N],
{
    type Error = Infallible;
    fn eval(&mut self, t: f64, y: &[f64; N]) -> Result<[f64; N], Infallible> {
        Ok((self.0)(t, y))
    }
}

/// Wraps an infallible closure as a [`VectorField`].
///
/// ```
/// use nh3d_sim::{infallible, VectorField};
/// let mut f = infallible(|_t: f64, y: &[f64; 1]| [-y[0]]);
/// assert_eq!(f.eval(0.0, &[2.0]), Ok([-2.0]));
/// ```
pub fn infallible<const N: usize, F>(f: F) -> InfallibleField<F>
where
    F: FnMut(f64, &[f64; N]) -> [f64; N],
{
    InfallibleField(f)
}

/// Identity function that pins a fallible closure's signature so that its
/// argument types can be inferred at the call site.
///
/// ```
/// use nh3d_sim::{fallible, VectorField};
/// let mut f = fallible(|_t, y: &[f64; 1]| {
///     if y[0] > 0.0 { Ok([-y[0]]) } else { Err("left the domain") }
/// });
/// assert_eq!(f.eval(0.0, &[-1.0]), Err("left the domain"));
/// ```
pub fn fallible<const N: usize, F, E>(f: F) -> F
where
    F: FnMut(f64, &[f64; N]) -> Result<[f64; N], E>,
{
    f
}
