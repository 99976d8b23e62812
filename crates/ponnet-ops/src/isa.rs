//! The widest vector instructions of this CPU, found once at run time, for the project's
//! own loops (gemm picks its kernels itself): without it they compile for the baseline
//! x86-64 (SSE2, 4 lanes) whatever the machine. [`limit_isa`] narrows the choice (tests and
//! benchmarks run the AVX2 path on an AVX-512 machine with it; the bit test of every copy
//! against the widest is `tests/instruction_sets.rs`, a binary of its own).

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction set the kernels' loops are compiled for, narrowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Isa {
    /// What every x86-64 (or other) CPU runs.
    Baseline,
    /// AVX2 with FMA (8 lanes of f32).
    Avx2,
    /// AVX-512 F/BW/VL/DQ (16 lanes).
    Avx512,
}

impl Isa {
    /// Every instruction set, narrowest first.
    pub const ALL: [Isa; 3] = [Isa::Baseline, Isa::Avx2, Isa::Avx512];
}

/// The widest [`Isa`] that [`limit_isa`] allows (`u8::MAX`: no limit).
static LIMIT: AtomicU8 = AtomicU8::new(u8::MAX);

/// The [`Isa`] the kernels run now: this CPU's widest, or less under [`limit_isa`].
pub fn isa() -> Isa {
    // `ALL` is indexed by discriminant; past its end (`u8::MAX`) there is no limit.
    let limit = Isa::ALL.get(usize::from(LIMIT.load(Ordering::Relaxed)));
    detected().min(limit.copied().unwrap_or(Isa::Avx512))
}

/// Lets the kernels use at most `widest` from now on (in every thread); returns the [`Isa`]
/// they use, which is narrower than `widest` where this CPU lacks it. Results are the same
/// on every instruction set: only the speed changes.
pub fn limit_isa(widest: Isa) -> Isa {
    LIMIT.store(widest as u8, Ordering::Relaxed);
    isa()
}

/// This CPU's widest [`Isa`], detected on the first call.
pub fn detected() -> Isa {
    static DETECTED: OnceLock<Isa> = OnceLock::new();
    *DETECTED.get_or_init(detect)
}
#[cfg(target_arch = "x86_64")]
fn detect() -> Isa {
    if std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512bw")
        && std::is_x86_feature_detected!("avx512vl")
        && std::is_x86_feature_detected!("avx512dq")
    {
        Isa::Avx512
    } else if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        Isa::Avx2
    } else {
        Isa::Baseline
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> Isa {
    Isa::Baseline
}

/// The AVX-512 mask with lanes `from..to` (of 16) set: the masked loads and stores of the
/// hand-written AVX-512 kernels (`strided`, `winograd::avx512`).
#[cfg(target_arch = "x86_64")]
pub(crate) fn lanes(from: usize, to: usize) -> u16 {
    let upto = |n: usize| if n >= 16 { u16::MAX } else { (1u16 << n) - 1 };
    upto(to) & !upto(from)
}

/// `fn $name(args) -> ret` running `$inner(args)` compiled for this CPU's [`isa`]:
/// `$inner` is `#[inline(always)]`, so its loops are inlined into a copy per instruction set
/// and vectorised at that width. Floating-point results are the same on every copy (no
/// contraction into FMA, no reassociation: only the lane count differs).
macro_rules! multiversion {
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? => $inner:path
    ) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[allow(clippy::too_many_arguments)]
                #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
                fn avx512($($arg: $ty),*) $(-> $ret)? {
                    $inner($($arg),*)
                }
                #[allow(clippy::too_many_arguments)]
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $inner($($arg),*)
                }
                match $crate::isa::isa() {
                    // SAFETY: `isa` found these features on this CPU.
                    $crate::isa::Isa::Avx512 => return unsafe { avx512($($arg),*) },
                    // SAFETY: as above.
                    $crate::isa::Isa::Avx2 => return unsafe { avx2($($arg),*) },
                    $crate::isa::Isa::Baseline => {}
                }
            }
            $inner($($arg),*)
        }
    };
}

pub(crate) use multiversion;
