// Fused CPU kernels for the planner's inference passes and the training crops (no autograd; see
// kernels/__init__.py).
//
// On CPU the bf16 planner's matmuls run on AMX at ~2 TFLOP/s, so what costs time is the
// elementwise work around them: eager PyTorch makes one pass over memory per op (first-layer
// add, LayerNorm, tanh, dtype casts, the four ops of ELU, the 512->1 output layer). Each kernel
// here does one pass, one row at a time while the row is in L1, and keeps float32 arithmetic
// whatever the storage dtype. Compiled on the machine that runs it (-march=native).
//
// NaN propagates as in PyTorch (no -ffast-math; -fno-trapping-math only lets floor vectorise):
// the planner relies on non-finite values being visible to replace them by the BC action.

#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <ATen/ops/empty.h>
#include <c10/util/BFloat16.h>
#include <torch/library.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <type_traits>
#include <vector>

namespace {

// Storage: float (float32) or uint16_t (bfloat16 bits), arithmetic always in float.
inline float to_float(float v) { return v; }
inline float to_float(uint16_t v) { return __builtin_bit_cast(float, static_cast<uint32_t>(v) << 16); }

// Raw storage pointer of a float32 or bfloat16 tensor.
template <typename T>
T* data(const at::Tensor& t) {
  if constexpr (std::is_same_v<T, float>) {
    return t.data_ptr<float>();
  } else {
    return reinterpret_cast<uint16_t*>(t.data_ptr<c10::BFloat16>());
  }
}

// ---- row kernels --------------------------------------------------------------------------
// AVX-512 intrinsics where the compiler targets it (-march=native on such a CPU): exp's 2^n by
// vscalefps, the tanh division by a reciprocal and one Newton step, bf16 stores by vcvtneps2bf16
// where the CPU has AVX512-BF16, bf16-output tanh by a Pade approximant (to 1e-4, below bf16's
// resolution); else loops the compiler vectorises itself. Otherwise the same results up to
// float32 rounding (the tests compare both builds against PyTorch).
#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__)
}  // namespace
#include <immintrin.h>
namespace {

inline __mmask16 tail_mask(int64_t k, int64_t h) {
  return h - k >= 16 ? static_cast<__mmask16>(0xFFFF) : static_cast<__mmask16>((1u << (h - k)) - 1u);
}

inline __m512 vload(const float* p, __mmask16 m) { return _mm512_maskz_loadu_ps(m, p); }
inline __m512 vload(const uint16_t* p, __mmask16 m) {
  const __m256i v = _mm256_maskz_loadu_epi16(m, p);
  return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(v), 16));
}

inline void vstore(float* p, __m512 v, __mmask16 m) { _mm512_mask_storeu_ps(p, m, v); }
inline void vstore(uint16_t* p, __m512 v, __mmask16 m) {
#if defined(__AVX512BF16__)
  // round to nearest even (float32 denormals, below 1.2e-38, become zero)
  const __m256i b = reinterpret_cast<__m256i>(_mm512_cvtneps_pbh(v));
#else
  const __m512i bits = _mm512_castps_si512(v);
  const __m512i lsb = _mm512_and_si512(_mm512_srli_epi32(bits, 16), _mm512_set1_epi32(1));
  __m512i r = _mm512_srli_epi32(_mm512_add_epi32(bits, _mm512_add_epi32(lsb, _mm512_set1_epi32(0x7fff))), 16);
  r = _mm512_mask_blend_epi32(_mm512_cmp_ps_mask(v, v, _CMP_UNORD_Q), r, _mm512_set1_epi32(0x7fc0));
  const __m256i b = _mm512_cvtepi32_epi16(r);
#endif
  _mm256_mask_storeu_epi16(p, m, b);
}

// expm1(x) for x <= 0, 16 lanes, by the method of the portable branch's expm1_neg_f (below).
// max(c, x) keeps a NaN x (vmaxps returns its second operand then).
inline __m512 expm1_neg_v(__m512 x) {
  x = _mm512_max_ps(_mm512_set1_ps(-87.3365447505531f), x);
  const __m512 n =
      _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)), _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693359375f), x);
  r = _mm512_fmadd_ps(n, _mm512_set1_ps(2.12194440e-4f), r);
  __m512 p = _mm512_set1_ps(1.9875691500e-4f);
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.3981999507e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(8.3334519073e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(4.1665795894e-2f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.6666665459e-1f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(5.0000001201e-1f));
  p = _mm512_fmadd_ps(p, _mm512_mul_ps(r, r), r);
  const __m512 one = _mm512_set1_ps(1.0f);
  return _mm512_add_ps(_mm512_scalef_ps(p, n), _mm512_sub_ps(_mm512_scalef_ps(one, n), one));
}

inline __m512 elu_v(__m512 x) {
  return _mm512_mask_blend_ps(_mm512_cmp_ps_mask(x, _mm512_setzero_ps(), _CMP_GT_OQ), expm1_neg_v(x), x);
}

inline __m512 abs_v(__m512 x) {
  return _mm512_castsi512_ps(_mm512_andnot_si512(_mm512_set1_epi32(INT32_MIN), _mm512_castps_si512(x)));
}

// t (>= 0) with the sign of x: tanh is odd.
inline __m512 with_sign_of(__m512 t, __m512 x) {
  const __m512i sign = _mm512_and_si512(_mm512_set1_epi32(INT32_MIN), _mm512_castps_si512(x));
  return _mm512_castsi512_ps(_mm512_or_si512(_mm512_castps_si512(t), sign));
}

inline __m512 tanh_v(__m512 x) {
  const __m512 ax = abs_v(x);
  const __m512 e = expm1_neg_v(_mm512_mul_ps(_mm512_set1_ps(-2.0f), ax));
  const __m512 d = _mm512_add_ps(_mm512_set1_ps(2.0f), e);  // in [1, 2]
  __m512 y = _mm512_rcp14_ps(d);
  y = _mm512_mul_ps(y, _mm512_fnmadd_ps(d, y, _mm512_set1_ps(2.0f)));  // one Newton step
  return with_sign_of(_mm512_mul_ps(_mm512_sub_ps(_mm512_setzero_ps(), e), y), x);
}

// tanh to ~1e-4 for bf16 results (8 bits, a rounding step of 4e-3 below 1): the [7/6] Pade
// approximant of tanh, exact to 1e-6 for |x| <= 3, clamped to 1 from |x| ~ 4.97 (where
// tanh > 1 - 1e-4 rounds to 1 in bf16 anyway); no exp, one reciprocal.
inline __m512 tanh_bf16_v(__m512 x) {
  const __m512 ax = _mm512_min_ps(_mm512_set1_ps(9.0f), abs_v(x));  // (keeps NaN; no overflow of x^6)
  const __m512 x2 = _mm512_mul_ps(ax, ax);
  __m512 p = _mm512_add_ps(x2, _mm512_set1_ps(378.0f));
  p = _mm512_fmadd_ps(p, x2, _mm512_set1_ps(17325.0f));
  p = _mm512_mul_ps(_mm512_fmadd_ps(p, x2, _mm512_set1_ps(135135.0f)), ax);
  __m512 q = _mm512_fmadd_ps(_mm512_set1_ps(28.0f), x2, _mm512_set1_ps(3150.0f));
  q = _mm512_fmadd_ps(q, x2, _mm512_set1_ps(62370.0f));
  q = _mm512_fmadd_ps(q, x2, _mm512_set1_ps(135135.0f));
  __m512 y = _mm512_rcp14_ps(q);
  y = _mm512_mul_ps(y, _mm512_fnmadd_ps(q, y, _mm512_set1_ps(2.0f)));
  return with_sign_of(_mm512_min_ps(_mm512_set1_ps(1.0f), _mm512_mul_ps(p, y)), x);
}

template <typename T>
void elu_row(T* x, const float* bias, int64_t h) {
  for (int64_t k = 0; k < h; k += 16) {
    const __mmask16 m = tail_mask(k, h);
    vstore(x + k, elu_v(_mm512_add_ps(vload(x + k, m), vload(bias + k, m))), m);
  }
}

template <typename T>
void tanh_row(T* x, int64_t n) {
  for (int64_t k = 0; k < n; k += 16) {
    const __mmask16 m = tail_mask(k, n);
    vstore(x + k, tanh_v(vload(x + k, m)), m);
  }
}

template <typename In>
float elu_dot_row(const In* x, const float* bias, const float* w, int64_t h) {
  __m512 acc = _mm512_setzero_ps();
  for (int64_t k = 0; k < h; k += 16) {
    const __mmask16 m = tail_mask(k, h);
    acc = _mm512_fmadd_ps(elu_v(_mm512_add_ps(vload(x + k, m), vload(bias + k, m))), vload(w + k, m), acc);
  }
  return _mm512_reduce_add_ps(acc);
}

template <typename Out>
void tanh_affine_row(const float* x, float mean, float rstd, const float* g, const float* b, Out* o, int64_t h) {
  const __m512 vm = _mm512_set1_ps(mean), vr = _mm512_set1_ps(rstd);
  for (int64_t k = 0; k < h; k += 16) {
    const __mmask16 m = tail_mask(k, h);
    const __m512 y = _mm512_fmadd_ps(_mm512_mul_ps(_mm512_sub_ps(vload(x + k, m), vm), vr), vload(g + k, m), vload(b + k, m));
    if constexpr (std::is_same_v<Out, float>) {
      vstore(o + k, tanh_v(y), m);
    } else {
      vstore(o + k, tanh_bf16_v(y), m);
    }
  }
}

// x = z + bias + sum_j a[j] * w[j] (w: adim rows of h); returns sum(x) (the LayerNorm mean's).
inline float first_layer_row(const float* z, const float* bias, const float* a, const float* w, int64_t adim,
                             int64_t h, float* x) {
  __m512 sum = _mm512_setzero_ps();
  for (int64_t k = 0; k < h; k += 16) {
    const __mmask16 m = tail_mask(k, h);
    __m512 v = _mm512_add_ps(vload(z + k, m), vload(bias + k, m));
    for (int64_t j = 0; j < adim; ++j) v = _mm512_fmadd_ps(_mm512_set1_ps(a[j]), vload(w + j * h + k, m), v);
    _mm512_mask_storeu_ps(x + k, m, v);
    sum = _mm512_add_ps(sum, v);  // (masked-off lanes are zero)
  }
  return _mm512_reduce_add_ps(sum);
}

#else  // portable: loops the compiler vectorises

// expm1(x) for x <= 0 to a few ulp, branch-free so that the loops vectorise: x = n ln2 + r with
// |r| <= ln2/2, expm1(r) by Cephes' expf polynomial (without its "+ 1", so no cancellation near
// 0), then expm1(x) = 2^n expm1(r) + (2^n - 1). NaN stays NaN (every comparison is false).
inline float expm1_neg_f(float x) {
  const float xc = x < -87.3365447505531f ? -87.3365447505531f : x;  // expm1 = -1 there anyway
  const float n = std::floor(xc * 1.44269504088896341f + 0.5f);
  const float r = xc - n * 0.693359375f + n * 2.12194440e-4f;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * r * r + r;
  const float scale = __builtin_bit_cast(float, (static_cast<int32_t>(n) + 127) << 23);
  return scale * p + (scale - 1.0f);
}

// ELU(alpha=1)
inline float elu_f(float x) { return x > 0.0f ? x : expm1_neg_f(x); }

// tanh(x) = -expm1(-2|x|) / (2 + expm1(-2|x|)), signed: exact-ish near 0, +-1 for large |x|.
inline float tanh_f(float x) {
  const float e = expm1_neg_f(-2.0f * std::fabs(x));
  return std::copysign(-e / (2.0f + e), x);
}

template <typename T>
inline T from_float(float v);
template <>
inline float from_float<float>(float v) {
  return v;
}
// Round to nearest even, as c10::BFloat16's constructor; NaN stays a (quiet) NaN.
template <>
inline uint16_t from_float<uint16_t>(float v) {
  const uint32_t bits = __builtin_bit_cast(uint32_t, v);
  const uint32_t rounded = (bits + 0x7fffu + ((bits >> 16) & 1u)) >> 16;
  return static_cast<uint16_t>(v != v ? 0x7fc0u : rounded);
}


inline float first_layer_row(const float* z, const float* bias, const float* a, const float* w, int64_t adim,
                             int64_t h, float* x) {
#pragma omp simd
  for (int64_t k = 0; k < h; ++k) x[k] = z[k] + bias[k];
  for (int64_t j = 0; j < adim; ++j) {  // (one pass per action dim: gcc vectorises these best)
    const float a_j = a[j];
    const float* wj = w + j * h;
#pragma omp simd
    for (int64_t k = 0; k < h; ++k) x[k] += a_j * wj[k];
  }
  float sum = 0.0f;
#pragma omp simd reduction(+ : sum)
  for (int64_t k = 0; k < h; ++k) sum += x[k];
  return sum;
}

template <typename T>
void elu_row(T* x, const float* bias, int64_t h) {
#pragma omp simd
  for (int64_t k = 0; k < h; ++k) x[k] = from_float<T>(elu_f(to_float(x[k]) + bias[k]));
}

template <typename T>
void tanh_row(T* x, int64_t n) {
#pragma omp simd
  for (int64_t k = 0; k < n; ++k) x[k] = from_float<T>(tanh_f(to_float(x[k])));
}

template <typename In>
float elu_dot_row(const In* x, const float* bias, const float* w, int64_t h) {
  float acc = 0.0f;
#pragma omp simd reduction(+ : acc)
  for (int64_t k = 0; k < h; ++k) acc += elu_f(to_float(x[k]) + bias[k]) * w[k];
  return acc;
}

template <typename Out>
void tanh_affine_row(const float* x, float mean, float rstd, const float* g, const float* b, Out* o, int64_t h) {
#pragma omp simd
  for (int64_t k = 0; k < h; ++k) o[k] = from_float<Out>(tanh_f((x[k] - mean) * rstd * g[k] + b[k]));
}

#endif

void check_cpu_contiguous(const at::Tensor& t, const char* name) {
  TORCH_CHECK(t.device().is_cpu(), "modem_planner: ", name, " must be a CPU tensor");
  TORCH_CHECK(t.is_contiguous(), "modem_planner: ", name, " must be contiguous");
}

void check_float(const at::Tensor& t, const char* name) {
  check_cpu_contiguous(t, name);
  TORCH_CHECK(t.scalar_type() == at::kFloat, "modem_planner: ", name, " must be float32, got ",
              t.scalar_type());
}

// A bias as float32 values (bf16 biases are converted once per call, so that the inner loops
// read one bf16 stream at most: GCC does not vectorise loops mixing two).
template <typename B>
std::vector<float> float_values(const B* p, int64_t n) {
  std::vector<float> out(n);
  for (int64_t i = 0; i < n; ++i) out[i] = to_float(p[i]);
  return out;
}

// Calls f.template operator()<T>() with T = float or uint16_t (bfloat16 bits) for t's dtype.
template <typename F>
void dispatch(const at::Tensor& t, const char* name, F&& f) {
  if (t.scalar_type() == at::kBFloat16) {
    f.template operator()<uint16_t>();
  } else {
    TORCH_CHECK(t.scalar_type() == at::kFloat, "modem_planner: ", name, " must be float32 or bfloat16, got ",
                t.scalar_type());
    f.template operator()<float>();
  }
}

template <typename Out>
void critic_hidden_impl(const at::Tensor& a, const at::Tensor& zw, const at::Tensor& bias, const at::Tensor& w_a,
                        const at::Tensor& ln_w, const at::Tensor& ln_b, double eps, at::Tensor& out) {
  const int64_t rows = a.size(0), adim = a.size(1), n = zw.size(0), h = zw.size(1), zstride = zw.stride(0);
  const float* ap = a.data_ptr<float>();
  const float* zp = zw.data_ptr<float>();
  const float* cp = bias.data_ptr<float>();
  const float* wp = w_a.data_ptr<float>();
  const float* gp = ln_w.data_ptr<float>();
  const float* bp = ln_b.data_ptr<float>();
  Out* op = data<Out>(out);
  const float inv_h = 1.0f / static_cast<float>(h);
  at::parallel_for(0, rows, 8, [&](int64_t begin, int64_t end) {
    std::vector<float> buf(h);
    float* x = buf.data();
    for (int64_t r = begin; r < end; ++r) {
      const float* z = zp + (r % n) * zstride;
      const float* ar = ap + r * adim;
      const float mean = first_layer_row(z, cp, ar, wp, adim, h, x) * inv_h;
      float sq = 0.0f;
#pragma omp simd reduction(+ : sq)
      for (int64_t k = 0; k < h; ++k) sq += (x[k] - mean) * (x[k] - mean);
      const float rstd = 1.0f / std::sqrt(sq * inv_h + static_cast<float>(eps));
      tanh_affine_row(x, mean, rstd, gp, bp, op + r * h, h);
    }
  });
}

// out[r] = tanh(LayerNorm(a[r] @ w_a + zw[r % N] + bias) * ln_w + ln_b): the critic's first
// layer (its latent part z @ W_z precomputed as zw, whose rows may be strided: a column block of
// all heads' z @ W_z), LayerNorm and tanh, in one pass.
void critic_hidden(const at::Tensor& a, const at::Tensor& zw, const at::Tensor& bias, const at::Tensor& w_a,
                   const at::Tensor& ln_w, const at::Tensor& ln_b, double eps, at::Tensor out) {
  check_float(a, "a");
  TORCH_CHECK(zw.device().is_cpu() && zw.scalar_type() == at::kFloat && zw.dim() == 2 && zw.stride(1) == 1,
              "modem_planner: zw must be a float32 CPU matrix with contiguous rows");
  check_float(bias, "bias");
  check_float(w_a, "w_a");
  check_float(ln_w, "ln_w");
  check_float(ln_b, "ln_b");
  check_cpu_contiguous(out, "out");
  TORCH_CHECK(a.dim() == 2 && zw.dim() == 2 && w_a.dim() == 2, "modem_planner: a, zw, w_a must be 2-D");
  const int64_t h = zw.size(1);
  TORCH_CHECK(zw.size(0) > 0 && a.size(0) % zw.size(0) == 0,
              "modem_planner: rows of a must be a multiple of rows of zw");
  TORCH_CHECK(w_a.size(0) == a.size(1) && w_a.size(1) == h, "modem_planner: w_a must be (A, H)");
  TORCH_CHECK(bias.numel() == h && ln_w.numel() == h && ln_b.numel() == h,
              "modem_planner: bias, ln_w, ln_b must have H values");
  TORCH_CHECK(out.dim() == 2 && out.size(0) == a.size(0) && out.size(1) == h, "modem_planner: out must be (R, H)");
  dispatch(out, "out", [&]<typename Out>() { critic_hidden_impl<Out>(a, zw, bias, w_a, ln_w, ln_b, eps, out); });
}

template <typename In>
void elu_dot_impl(const at::Tensor& x, const float* cp, const at::Tensor& w, double b, at::Tensor& out) {
  const int64_t rows = x.size(0), h = x.size(1);
  const In* xp = data<In>(x);
  const float* wp = w.data_ptr<float>();
  float* op = out.data_ptr<float>();
  at::parallel_for(0, rows, 16, [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) op[r] = elu_dot_row(xp + r * h, cp, wp, h) + static_cast<float>(b);
  });
}

// out[r] = ELU(x[r] + bias) . w + b in float32: the bias and ELU of the critics' last hidden
// layer (x = its matmul without bias) and their scalar output layer in one pass.
// x: (R, H) and bias (H,) float32 or bfloat16; w: (H,) float32.
at::Tensor elu_dot(const at::Tensor& x, const at::Tensor& bias, const at::Tensor& w, double b) {
  check_cpu_contiguous(x, "x");
  check_cpu_contiguous(bias, "bias");
  check_float(w, "w");
  TORCH_CHECK(x.dim() == 2 && w.numel() == x.size(1) && bias.numel() == x.size(1),
              "modem_planner: x must be (R, H), bias and w (H,)");
  at::Tensor out = at::empty({x.size(0)}, x.options().dtype(at::kFloat));
  std::vector<float> bias_f;
  dispatch(bias, "bias", [&]<typename B>() { bias_f = float_values(data<B>(bias), bias.numel()); });
  dispatch(x, "x", [&]<typename In>() { elu_dot_impl<In>(x, bias_f.data(), w, b, out); });
  return out;
}

template <typename T>
void bias_elu_impl(at::Tensor& x, const float* bias, int64_t members, int64_t h) {
  T* p = data<T>(x);
  const int64_t rows = x.numel() / h, per_member = rows / members;
  at::parallel_for(0, rows, std::max<int64_t>(1, 16384 / h), [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) elu_row(p + r * h, bias + (r / per_member) * h, h);
  });
}

// x = ELU(x + bias) in place, computed in float32 (bf16 storage: one rounding, at the store).
// x: (..., H) float32 or bfloat16; bias: None, H values, or E x H values for x = (E, N, H)
// (ensemble members, each with its own bias row), float32 or bfloat16.
void bias_elu_(at::Tensor x, const std::optional<at::Tensor>& bias) {
  check_cpu_contiguous(x, "x");
  if (x.numel() == 0) return;
  const int64_t h = x.dim() == 0 ? 1 : x.size(-1);
  if (!bias.has_value()) {
    const std::vector<float> zeros(h, 0.0f);
    dispatch(x, "x", [&]<typename T>() { bias_elu_impl<T>(x, zeros.data(), 1, h); });
    return;
  }
  check_cpu_contiguous(*bias, "bias");
  TORCH_CHECK(x.dim() >= 1 && bias->dim() >= 1 && bias->size(-1) == h,
              "modem_planner: bias must end with x's last dim");
  const int64_t members = bias->numel() / h;
  TORCH_CHECK(members == 1 || (x.dim() == 3 && x.size(0) == members),
              "modem_planner: a bias of E rows needs x of shape (E, N, H)");
  std::vector<float> bias_f;
  dispatch(*bias, "bias", [&]<typename B>() { bias_f = float_values(data<B>(*bias), members * h); });
  dispatch(x, "x", [&]<typename T>() { bias_elu_impl<T>(x, bias_f.data(), members, h); });
}

// out = tanh(x), computed in float32 (bf16 storage: one rounding, at the store); out may be x.
// PyTorch's CPU tanh is several times slower than its sigmoid in both dtypes.
void tanh_out(const at::Tensor& x, at::Tensor out) {
  check_cpu_contiguous(x, "x");
  check_cpu_contiguous(out, "out");
  TORCH_CHECK(out.scalar_type() == x.scalar_type() && out.numel() == x.numel(),
              "modem_planner: out must be x's dtype and size");
  const int64_t n = x.numel(), chunk = 16384;
  dispatch(x, "x", [&]<typename T>() {
    const T* src = data<T>(x);
    T* dst = data<T>(out);
    at::parallel_for(0, (n + chunk - 1) / chunk, 1, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) {
        const int64_t k = i * chunk, len = std::min(chunk, n - k);
        if (dst != src) std::copy(src + k, src + k + len, dst + k);
        tanh_row(dst + k, len);
      }
    });
  });
}

// ---- random-shift crops of frame stacks (the training path's augmentation) ---------------------
// Stack s of a window is frames s .. s+F-1 of it; its crop at integer shift (dy, dx) is pixel
// (y, x) <- (clamp(y + dy - pad), clamp(x + dx - pad)) of every frame: the replicate-padded
// random shift of layers.random_shift. One pass from the stored frames (uint8 read as x / 255,
// exactly the float32 division PyTorch makes, or float32 / bf16 values) to the channels-last
// crop in the output dtype: no float32 copy of the window, no stacked copy, no padded buffer.
template <typename Out>
Out store_value(float v) {
  if constexpr (std::is_same_v<Out, float>) {
    return v;
  } else {  // round to nearest even, as c10::BFloat16's constructor; NaN stays a quiet NaN
    const uint32_t bits = __builtin_bit_cast(uint32_t, v);
    return static_cast<uint16_t>(v != v ? 0x7fc0u : (bits + 0x7fffu + ((bits >> 16) & 1u)) >> 16);
  }
}

// One output row: pixel x reads column cols[x] of each frame's source row (frames sl apart).
// kStack, kC > 0: compile-time sizes (the common RGB, 2-frame case, unrolled); 0: run-time.
template <int kStack, int kC, typename In, typename Out>
inline void crop_row(const In* rows, const int64_t* cols, int64_t w, int64_t stack_rt, int64_t c_rt, int64_t sl,
                     int64_t sc, const Out* table, Out* o) {
  const int64_t stack = kStack > 0 ? kStack : stack_rt, c_n = kC > 0 ? kC : c_rt;
  for (int64_t x = 0; x < w; ++x) {  // (writes in output order: one pass over the row)
    const In* p = rows + cols[x];
    for (int64_t j = 0; j < stack; ++j, p += sl) {
      for (int64_t c = 0; c < c_n; ++c) {
        if constexpr (std::is_same_v<In, uint8_t>) {
          *o++ = table[p[c * sc]];
        } else {
          *o++ = store_value<Out>(static_cast<float>(p[c * sc]));
        }
      }
    }
  }
}

template <typename In, typename Out>
void shift_crop_impl(const at::Tensor& frames, int64_t first, const int64_t* dy, const int64_t* dx, int64_t pad,
                     int64_t stack, Out* op) {
  const int64_t b_n = frames.size(0), c_n = frames.size(2), h = frames.size(3), w = frames.size(4);
  const int64_t sb = frames.stride(0), sl = frames.stride(1), sc = frames.stride(2), sh = frames.stride(3),
                sw = frames.stride(4);
  const In* src = frames.data_ptr<In>();
  const int64_t k_n = stack * c_n;  // channels of a stack: frame-major, then the camera's channels
  // uint8: a table of the 256 stored values (the same division and rounding as PyTorch's ops)
  Out table[256];
  if constexpr (std::is_same_v<In, uint8_t>) {
    for (int i = 0; i < 256; ++i) table[i] = store_value<Out>(static_cast<float>(i) / 255.0f);
  }
  const bool rgb_pairs = stack == 2 && c_n == 3;
  at::parallel_for(0, b_n * h, 16, [&](int64_t begin, int64_t end) {
    std::vector<int64_t> cols(w);
    int64_t cols_of = -1;
    for (int64_t r = begin; r < end; ++r) {
      const int64_t b = r / h, y = r % h;
      if (cols_of != b) {
        for (int64_t x = 0; x < w; ++x) cols[x] = std::clamp<int64_t>(x + dx[b] - pad, 0, w - 1) * sw;
        cols_of = b;
      }
      const int64_t row = std::clamp<int64_t>(y + dy[b] - pad, 0, h - 1);
      const In* rows = src + b * sb + first * sl + row * sh;  // frame `first`, this source row
      Out* o = op + r * w * k_n;
      if (rgb_pairs) {
        crop_row<2, 3>(rows, cols.data(), w, stack, c_n, sl, sc, table, o);
      } else {
        crop_row<0, 0>(rows, cols.data(), w, stack, c_n, sl, sc, table, o);
      }
    }
  });
}

// out (B, H, W, F*C): the crops of the stacks of frames first .. first+F-1 of `frames`
// (B, L, C, H, W; uint8, float32 or bfloat16, any strides), image b at shift (dy[b], dx[b]);
// out float32 or bfloat16, contiguous.
void shift_crop(const at::Tensor& frames, int64_t first, const at::Tensor& dy, const at::Tensor& dx, int64_t pad,
                int64_t stack, at::Tensor out) {
  TORCH_CHECK(frames.device().is_cpu() && frames.dim() == 5, "modem_planner: frames must be a (B, L, C, H, W) CPU tensor");
  const int64_t b_n = frames.size(0), c_n = frames.size(2), h = frames.size(3), w = frames.size(4);
  TORCH_CHECK(stack >= 1 && first >= 0 && first + stack <= frames.size(1),
              "modem_planner: frames first .. first+stack-1 must lie in the window");
  TORCH_CHECK(pad >= 0, "modem_planner: pad must be >= 0");
  for (const at::Tensor* t : {&dy, &dx}) {
    check_cpu_contiguous(*t, "dy/dx");
    TORCH_CHECK(t->scalar_type() == at::kLong && t->numel() == b_n, "modem_planner: dy, dx must be (B,) int64");
  }
  check_cpu_contiguous(out, "out");
  TORCH_CHECK(out.dim() == 4 && out.size(0) == b_n && out.size(1) == h && out.size(2) == w &&
                  out.size(3) == stack * c_n,
              "modem_planner: out must be (B, H, W, stack * C)");
  const int64_t* dyp = dy.data_ptr<int64_t>();
  const int64_t* dxp = dx.data_ptr<int64_t>();
  const at::ScalarType in = frames.scalar_type();
  TORCH_CHECK(in == at::kByte || in == at::kFloat || in == at::kBFloat16,
              "modem_planner: frames must be uint8, float32 or bfloat16, got ", in);
  dispatch(out, "out", [&]<typename Out>() {
    Out* op = data<Out>(out);
    if (in == at::kByte) {
      shift_crop_impl<uint8_t, Out>(frames, first, dyp, dxp, pad, stack, op);
    } else if (in == at::kFloat) {
      shift_crop_impl<float, Out>(frames, first, dyp, dxp, pad, stack, op);
    } else {
      shift_crop_impl<c10::BFloat16, Out>(frames, first, dyp, dxp, pad, stack, op);
    }
  });
}

}  // namespace

TORCH_LIBRARY(modem_planner, m) {
  m.def("critic_hidden(Tensor a, Tensor zw, Tensor bias, Tensor w_a, Tensor ln_w, Tensor ln_b, float eps, Tensor(o!) out) -> ()");
  m.def("elu_dot(Tensor x, Tensor bias, Tensor w, float b) -> Tensor");
  m.def("bias_elu_(Tensor(x!) x, Tensor? bias) -> ()");
  m.def("tanh_out(Tensor x, Tensor(o!) out) -> ()");
  m.def("shift_crop(Tensor frames, int first, Tensor dy, Tensor dx, int pad, int stack, Tensor(o!) out) -> ()");
}

TORCH_LIBRARY_IMPL(modem_planner, CPU, m) {
  m.impl("critic_hidden", critic_hidden);
  m.impl("elu_dot", elu_dot);
  m.impl("bias_elu_", bias_elu_);
  m.impl("tanh_out", tanh_out);
  m.impl("shift_crop", shift_crop);
}
