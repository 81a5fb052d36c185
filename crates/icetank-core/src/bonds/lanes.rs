//! Eight f64 lanes in SIMD registers: one AVX-512 register or two AVX2 registers.
//!
//! Written with `std::arch` intrinsics rather than arrays left to the auto-vectoriser: on
//! arrays, the compiler vectorised parts of the bond update across the x, y, z of one lane
//! and left the rest scalar. Every operation is the IEEE one of its scalar counterpart
//! (add, sub, mul, div, sqrt, sign flips, ordered compares), so a lane computes the bits the
//! scalar code computes.
//!
//! The types are private to the bond pass and made only inside functions compiled for, and
//! dispatched on, their instruction set ([`super::pass`]); their safe methods rely on that.

use crate::math::{Real, Vec3};

/// Bonds per block.
pub const LANES: usize = 8;

/// Eight reals and what is done with them.
pub trait Lanes: Copy {
    /// Eight booleans.
    type Mask: Copy;
    fn splat(x: Real) -> Self;
    fn from_array(a: [Real; LANES]) -> Self;
    fn to_array(self) -> [Real; LANES];
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    fn sqrt(self) -> Self;
    fn neg(self) -> Self;
    fn abs(self) -> Self;
    fn lt(self, o: Self) -> Self::Mask;
    fn gt(self, o: Self) -> Self::Mask;
    fn eq(self, o: Self) -> Self::Mask;
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn mask_to_array(m: Self::Mask) -> [bool; LANES];
    fn mask_from_array(m: [bool; LANES]) -> Self::Mask;
    /// `if m { a } else { b }`, lane-wise.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;

    /// min as `f64::min` gives it for numbers.
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        Self::select(o.lt(self), o, self)
    }

    /// max as `f64::max` gives it for numbers.
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        Self::select(o.gt(self), o, self)
    }

    /// `r[l] = *base.add(offsets[l])`.
    ///
    /// # Safety
    /// Every `base + offsets[l]` is in bounds of one allocation.
    unsafe fn gather(base: *const Real, offsets: &[i64; LANES]) -> Self;

    /// `*base.add(offsets[l]) = self[l]` where `mask[l]`.
    ///
    /// # Safety
    /// As [`Lanes::gather`], for writing.
    #[inline(always)]
    unsafe fn scatter(self, base: *mut Real, offsets: &[i64; LANES], mask: [bool; LANES]) {
        let v = self.to_array();
        for l in 0..LANES {
            if mask[l] {
                // SAFETY: the caller's.
                unsafe { *base.add(offsets[l] as usize) = v[l] };
            }
        }
    }
}

/// Eight vectors.
#[derive(Clone, Copy)]
pub struct V<R> {
    pub x: R,
    pub y: R,
    pub z: R,
}

impl<R: Lanes> V<R> {
    #[inline(always)]
    pub fn from_components([x, y, z]: [R; 3]) -> Self {
        V { x, y, z }
    }

    #[inline(always)]
    pub fn components(self) -> [R; 3] {
        [self.x, self.y, self.z]
    }

    #[inline(always)]
    pub fn zero() -> Self {
        V { x: R::splat(0.0), y: R::splat(0.0), z: R::splat(0.0) }
    }

    #[inline(always)]
    pub fn add(self, o: Self) -> Self {
        V { x: self.x.add(o.x), y: self.y.add(o.y), z: self.z.add(o.z) }
    }

    #[inline(always)]
    pub fn sub(self, o: Self) -> Self {
        V { x: self.x.sub(o.x), y: self.y.sub(o.y), z: self.z.sub(o.z) }
    }

    #[inline(always)]
    pub fn scale(self, s: R) -> Self {
        V { x: self.x.mul(s), y: self.y.mul(s), z: self.z.mul(s) }
    }

    /// In glam's `DVec3::dot` order: (x x' + y y') + z z'.
    #[inline(always)]
    pub fn dot(self, o: Self) -> R {
        self.x.mul(o.x).add(self.y.mul(o.y)).add(self.z.mul(o.z))
    }

    /// As glam's `DVec3::cross`.
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        V {
            x: self.y.mul(o.z).sub(o.y.mul(self.z)),
            y: self.z.mul(o.x).sub(o.z.mul(self.x)),
            z: self.x.mul(o.y).sub(o.x.mul(self.y)),
        }
    }

    #[inline(always)]
    pub fn select(m: R::Mask, a: Self, b: Self) -> Self {
        V { x: R::select(m, a.x, b.x), y: R::select(m, a.y, b.y), z: R::select(m, a.z, b.z) }
    }

    /// [`crate::math::project_keep_length`] in lanes.
    #[inline(always)]
    pub fn project_keep_length(self, n: Self) -> Self {
        let len2 = self.dot(self);
        let p = self.sub(n.scale(self.dot(n)));
        let plen2 = p.dot(p);
        let kept = p.scale(len2.div(plen2).sqrt());
        let zero = R::splat(0.0);
        V::select(len2.eq(zero), self, V::select(plen2.eq(zero), V::zero(), kept))
    }

    #[inline(always)]
    pub fn lanes(self) -> [Vec3; LANES] {
        let (x, y, z) = (self.x.to_array(), self.y.to_array(), self.z.to_array());
        std::array::from_fn(|l| Vec3::new(x[l], y[l], z[l]))
    }
}

#[cfg(target_arch = "x86_64")]
pub mod x86 {
    use super::{LANES, Lanes, Real};
    use std::arch::x86_64::*;

    /// One 512-bit register. Made only where AVX-512 F and DQ are present.
    #[derive(Clone, Copy)]
    pub struct Zmm(__m512d);

    /// Two 256-bit registers. Made only where AVX2 is present.
    #[derive(Clone, Copy)]
    pub struct Ymm2(__m256d, __m256d);

    // SAFETY (every `unsafe` block below): the type exists only on a processor with the
    // instructions (module documentation); pointers are the caller's contract.
    impl Lanes for Zmm {
        type Mask = __mmask8;
        #[inline(always)]
        fn splat(x: Real) -> Self {
            unsafe { Zmm(_mm512_set1_pd(x)) }
        }
        #[inline(always)]
        fn from_array(a: [Real; LANES]) -> Self {
            unsafe { Zmm(_mm512_loadu_pd(a.as_ptr())) }
        }
        #[inline(always)]
        fn to_array(self) -> [Real; LANES] {
            let mut a = [0.0; LANES];
            unsafe { _mm512_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            unsafe { Zmm(_mm512_add_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            unsafe { Zmm(_mm512_sub_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            unsafe { Zmm(_mm512_mul_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            unsafe { Zmm(_mm512_div_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            unsafe { Zmm(_mm512_sqrt_pd(self.0)) }
        }
        #[inline(always)]
        fn neg(self) -> Self {
            unsafe { Zmm(_mm512_xor_pd(self.0, _mm512_set1_pd(-0.0))) }
        }
        #[inline(always)]
        fn abs(self) -> Self {
            unsafe { Zmm(_mm512_andnot_pd(_mm512_set1_pd(-0.0), self.0)) }
        }
        #[inline(always)]
        fn lt(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn gt(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_GT_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn eq(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_EQ_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn or(a: __mmask8, b: __mmask8) -> __mmask8 {
            a | b
        }
        #[inline(always)]
        fn mask_to_array(m: __mmask8) -> [bool; LANES] {
            std::array::from_fn(|l| m & (1 << l) != 0)
        }
        #[inline(always)]
        fn mask_from_array(m: [bool; LANES]) -> __mmask8 {
            m.iter().enumerate().fold(0u8, |k, (l, &b)| k | (u8::from(b) << l))
        }
        #[inline(always)]
        fn select(m: __mmask8, a: Self, b: Self) -> Self {
            unsafe { Zmm(_mm512_mask_blend_pd(m, b.0, a.0)) }
        }
        #[inline(always)]
        unsafe fn gather(base: *const Real, offsets: &[i64; LANES]) -> Self {
            unsafe { Zmm(_mm512_i64gather_pd::<8>(_mm512_loadu_si512(offsets.as_ptr() as *const __m512i), base)) }
        }
        #[inline(always)]
        unsafe fn scatter(self, base: *mut Real, offsets: &[i64; LANES], mask: [bool; LANES]) {
            let k = Self::mask_from_array(mask);
            unsafe {
                let o = _mm512_loadu_si512(offsets.as_ptr() as *const __m512i);
                _mm512_mask_i64scatter_pd::<8>(base, k, o, self.0);
            }
        }
    }

    impl Ymm2 {
        #[inline(always)]
        fn map(self, o: Self, f: impl Fn(__m256d, __m256d) -> __m256d) -> Self {
            Ymm2(f(self.0, o.0), f(self.1, o.1))
        }
    }

    impl Lanes for Ymm2 {
        type Mask = (__m256d, __m256d);
        #[inline(always)]
        fn splat(x: Real) -> Self {
            unsafe { Ymm2(_mm256_set1_pd(x), _mm256_set1_pd(x)) }
        }
        #[inline(always)]
        fn from_array(a: [Real; LANES]) -> Self {
            unsafe { Ymm2(_mm256_loadu_pd(a.as_ptr()), _mm256_loadu_pd(a.as_ptr().add(4))) }
        }
        #[inline(always)]
        fn to_array(self) -> [Real; LANES] {
            let mut a = [0.0; LANES];
            unsafe {
                _mm256_storeu_pd(a.as_mut_ptr(), self.0);
                _mm256_storeu_pd(a.as_mut_ptr().add(4), self.1);
            }
            a
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            self.map(o, |a, b| unsafe { _mm256_add_pd(a, b) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            self.map(o, |a, b| unsafe { _mm256_sub_pd(a, b) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            self.map(o, |a, b| unsafe { _mm256_mul_pd(a, b) })
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            self.map(o, |a, b| unsafe { _mm256_div_pd(a, b) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            self.map(self, |a, _| unsafe { _mm256_sqrt_pd(a) })
        }
        #[inline(always)]
        fn neg(self) -> Self {
            self.map(Self::splat(-0.0), |a, s| unsafe { _mm256_xor_pd(a, s) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            self.map(Self::splat(-0.0), |a, s| unsafe { _mm256_andnot_pd(s, a) })
        }
        #[inline(always)]
        fn lt(self, o: Self) -> Self::Mask {
            let m = self.map(o, |a, b| unsafe { _mm256_cmp_pd::<_CMP_LT_OQ>(a, b) });
            (m.0, m.1)
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self::Mask {
            let m = self.map(o, |a, b| unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(a, b) });
            (m.0, m.1)
        }
        #[inline(always)]
        fn eq(self, o: Self) -> Self::Mask {
            let m = self.map(o, |a, b| unsafe { _mm256_cmp_pd::<_CMP_EQ_OQ>(a, b) });
            (m.0, m.1)
        }
        #[inline(always)]
        fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask {
            unsafe { (_mm256_or_pd(a.0, b.0), _mm256_or_pd(a.1, b.1)) }
        }
        #[inline(always)]
        fn mask_to_array(m: Self::Mask) -> [bool; LANES] {
            let bits = unsafe { _mm256_movemask_pd(m.0) | (_mm256_movemask_pd(m.1) << 4) };
            std::array::from_fn(|l| bits & (1 << l) != 0)
        }
        #[inline(always)]
        fn mask_from_array(m: [bool; LANES]) -> Self::Mask {
            let bits = |l: usize| if m[l] { -1i64 } else { 0 };
            unsafe {
                (
                    _mm256_castsi256_pd(_mm256_set_epi64x(bits(3), bits(2), bits(1), bits(0))),
                    _mm256_castsi256_pd(_mm256_set_epi64x(bits(7), bits(6), bits(5), bits(4))),
                )
            }
        }
        #[inline(always)]
        fn select(m: Self::Mask, a: Self, b: Self) -> Self {
            unsafe { Ymm2(_mm256_blendv_pd(b.0, a.0, m.0), _mm256_blendv_pd(b.1, a.1, m.1)) }
        }
        #[inline(always)]
        unsafe fn gather(base: *const Real, offsets: &[i64; LANES]) -> Self {
            unsafe {
                let lo = _mm256_loadu_si256(offsets.as_ptr() as *const __m256i);
                let hi = _mm256_loadu_si256(offsets.as_ptr().add(4) as *const __m256i);
                Ymm2(_mm256_i64gather_pd::<8>(base, lo), _mm256_i64gather_pd::<8>(base, hi))
            }
        }
    }
}
