//! The hidden layers' nonlinearities as scalar math: [`Activation`] and the rational
//! [`fast_tanh`] (the vectorized kernels over slices are in `kernels`).

/// Inputs are clamped to ±this before the rational tanh approximation.
const TANH_CLAMP: f32 = 7.905_311;

/// Fast tanh: clamped odd 13/6 rational minimax approximation (the classic
/// coefficient set also used by Eigen); max abs error vs. exact tanh over
/// [-10, 10] is below 5e-7 (see tests).
#[inline(always)]
pub fn fast_tanh(x: f32) -> f32 {
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_7e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-TANH_CLAMP, TANH_CLAMP);
    let x2 = x * x;
    let mut p = A13;
    p = p * x2 + A11;
    p = p * x2 + A9;
    p = p * x2 + A7;
    p = p * x2 + A5;
    p = p * x2 + A3;
    p = p * x2 + A1;
    p *= x;
    let mut q = B6;
    q = q * x2 + B4;
    q = q * x2 + B2;
    q = q * x2 + B0;
    (p / q).clamp(-1.0, 1.0)
}

/// The nonlinearity of the hidden layers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// tanh (the paper's actor and critic; [`fast_tanh`]).
    #[default]
    Tanh,
    /// ELU with α = 1: x for x > 0, eˣ − 1 otherwise (rsl_rl's default, the joint-space recipe),
    /// eˣ − 1 by `kernels::expm1_nonpositive`.
    Elu,
}

impl Activation {
    /// The name used in configuration files and metadata: `tanh` or `elu`.
    pub fn name(self) -> &'static str {
        match self {
            Activation::Tanh => "tanh",
            Activation::Elu => "elu",
        }
    }

    /// The derivative expressed through the activation's output `y`: 1 − y² for tanh; 1 for
    /// y > 0 and y + 1 (= eˣ) otherwise for ELU.
    #[inline(always)]
    pub fn derivative_from_output(self, y: f32) -> f32 {
        match self {
            Activation::Tanh => 1.0 - y * y,
            Activation::Elu => {
                if y > 0.0 {
                    1.0
                } else {
                    y + 1.0
                }
            }
        }
    }
}
