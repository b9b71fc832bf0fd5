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
