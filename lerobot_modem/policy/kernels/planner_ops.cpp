// Fused CPU kernels for the planner's inference passes (no autograd; see kernels/__init__.py).
//
// On CPU the bf16 planner's matmuls run on AMX at ~2 TFLOP/s, so what costs time is the
// elementwise work around them: eager PyTorch makes one pass over memory per op (first-layer
// add, LayerNorm, tanh, dtype casts, the four ops of ELU, the 512->1 output layer). Each kernel
// here does one pass, one row at a time while the row is in L1, and keeps float32 arithmetic
// whatever the storage dtype. Compiled on the machine that runs it (-march=native).
//
// NaN propagates as in PyTorch (no -ffast-math; -fno-trapping-math only lets floor vectorise): the planner relies on non-finite values being
// visible to replace them by the BC action.

#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <ATen/ops/empty.h>
#include <c10/util/BFloat16.h>
#include <torch/library.h>

#include <cmath>
#include <algorithm>
#include <cstdint>
#include <optional>
#include <type_traits>
#include <vector>

namespace {

// expf to ~1 ulp (Cephes' polynomial), branch-free so that the loops vectorise.
inline float exp_f(float x) {
  float xc = x > 88.3762626647949f ? 88.3762626647949f : x;
  xc = xc < -87.3365447505531f ? -87.3365447505531f : xc;  // NaN passes both (comparisons false)
  float n = std::floor(xc * 1.44269504088896341f + 0.5f);
  float r = xc - n * 0.693359375f + n * 2.12194440e-4f;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * r * r + r + 1.0f;
  const int32_t e = (static_cast<int32_t>(n) + 127) << 23;
  return p * __builtin_bit_cast(float, e);
}

// expm1 for x <= 0 to a few ulp: a Taylor polynomial near 0, where exp(x) - 1 would cancel
// (its absolute error, 6e-8, is all of expm1(x) for |x| < 1e-7), exp(x) - 1 below -0.5.
inline float expm1_neg_f(float x) {
  float p = x * (1.0f / 5040.0f) + (1.0f / 720.0f);
  p = p * x + (1.0f / 120.0f);
  p = p * x + (1.0f / 24.0f);
  p = p * x + (1.0f / 6.0f);
  p = p * x + 0.5f;
  p = p * x * x + x;
  return std::fabs(x) < 0.5f ? p : exp_f(x) - 1.0f;  // NaN takes the exp branch and stays NaN
}

// ELU(alpha=1)
inline float elu_f(float x) { return x > 0.0f ? x : expm1_neg_f(x); }

inline float tanh_f(float x) {
  float t = exp_f(-2.0f * std::fabs(x));
  return std::copysign((1.0f - t) / (1.0f + t), x);
}

// Storage: float (float32) or uint16_t (bfloat16 bits), arithmetic always in float.
inline float to_float(float v) { return v; }
inline float to_float(uint16_t v) { return __builtin_bit_cast(float, static_cast<uint32_t>(v) << 16); }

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

// Raw storage pointer of a float32 or bfloat16 tensor.
template <typename T>
T* data(const at::Tensor& t) {
  if constexpr (std::is_same_v<T, float>) {
    return t.data_ptr<float>();
  } else {
    return reinterpret_cast<uint16_t*>(t.data_ptr<c10::BFloat16>());
  }
}

void check_cpu_contiguous(const at::Tensor& t, const char* name) {
  TORCH_CHECK(t.device().is_cpu(), "modem_planner: ", name, " must be a CPU tensor");
  TORCH_CHECK(t.is_contiguous(), "modem_planner: ", name, " must be contiguous");
}

void check_float(const at::Tensor& t, const char* name) {
  check_cpu_contiguous(t, name);
  TORCH_CHECK(t.scalar_type() == at::kFloat, "modem_planner: ", name, " must be float32, got ",
              t.scalar_type());
}

template <typename Out>
void critic_hidden_impl(const at::Tensor& a, const at::Tensor& zw, const at::Tensor& bias, const at::Tensor& w_a,
                        const at::Tensor& ln_w, const at::Tensor& ln_b, double eps, at::Tensor& out) {
  const int64_t rows = a.size(0), adim = a.size(1), n = zw.size(0), h = zw.size(1);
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
      const float* z = zp + (r % n) * h;
      const float* ar = ap + r * adim;
#pragma omp simd
      for (int64_t k = 0; k < h; ++k) x[k] = z[k] + cp[k];
      for (int64_t j = 0; j < adim; ++j) {
        const float aj = ar[j];
        const float* w = wp + j * h;
#pragma omp simd
        for (int64_t k = 0; k < h; ++k) x[k] += aj * w[k];
      }
      float sum = 0.0f;
#pragma omp simd reduction(+ : sum)
      for (int64_t k = 0; k < h; ++k) sum += x[k];
      const float mean = sum * inv_h;
      float sq = 0.0f;
#pragma omp simd reduction(+ : sq)
      for (int64_t k = 0; k < h; ++k) sq += (x[k] - mean) * (x[k] - mean);
      const float rstd = 1.0f / std::sqrt(sq * inv_h + static_cast<float>(eps));
      Out* o = op + r * h;
#pragma omp simd
      for (int64_t k = 0; k < h; ++k) o[k] = from_float<Out>(tanh_f((x[k] - mean) * rstd * gp[k] + bp[k]));
    }
  });
}

// out[r] = tanh(LayerNorm(a[r] @ w_a + zw[r % N] + bias) * ln_w + ln_b): the critic's first
// layer (its latent part z @ W_z precomputed once per head as zw), LayerNorm and tanh, in one pass.
void critic_hidden(const at::Tensor& a, const at::Tensor& zw, const at::Tensor& bias, const at::Tensor& w_a,
                   const at::Tensor& ln_w, const at::Tensor& ln_b, double eps, at::Tensor out) {
  check_float(a, "a");
  check_float(zw, "zw");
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
  if (out.scalar_type() == at::kBFloat16) {
    critic_hidden_impl<uint16_t>(a, zw, bias, w_a, ln_w, ln_b, eps, out);
  } else {
    TORCH_CHECK(out.scalar_type() == at::kFloat, "modem_planner: out must be float32 or bfloat16");
    critic_hidden_impl<float>(a, zw, bias, w_a, ln_w, ln_b, eps, out);
  }
}

template <typename In>
void elu_dot_impl(const at::Tensor& x, const at::Tensor& bias, const at::Tensor& w, double b, at::Tensor& out) {
  const int64_t rows = x.size(0), h = x.size(1);
  const In* xp = data<In>(x);
  const float* cp = bias.data_ptr<float>();
  const float* wp = w.data_ptr<float>();
  float* op = out.data_ptr<float>();
  at::parallel_for(0, rows, 16, [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      const In* xr = xp + r * h;
      float acc = 0.0f;
#pragma omp simd reduction(+ : acc)
      for (int64_t k = 0; k < h; ++k) acc += elu_f(to_float(xr[k]) + cp[k]) * wp[k];
      op[r] = acc + static_cast<float>(b);
    }
  });
}

// out[r] = ELU(x[r] + bias) . w + b in float32: the bias and ELU of the critics' last hidden
// layer (x = its matmul without bias) and their scalar output layer in one pass.
// x: (R, H) float32 or bfloat16; bias, w: (H,) float32.
at::Tensor elu_dot(const at::Tensor& x, const at::Tensor& bias, const at::Tensor& w, double b) {
  check_cpu_contiguous(x, "x");
  check_float(bias, "bias");
  check_float(w, "w");
  TORCH_CHECK(x.dim() == 2 && w.numel() == x.size(1) && bias.numel() == x.size(1),
              "modem_planner: x must be (R, H), bias and w (H,)");
  at::Tensor out = at::empty({x.size(0)}, x.options().dtype(at::kFloat));
  if (x.scalar_type() == at::kBFloat16) {
    elu_dot_impl<uint16_t>(x, bias, w, b, out);
  } else {
    TORCH_CHECK(x.scalar_type() == at::kFloat, "modem_planner: x must be float32 or bfloat16");
    elu_dot_impl<float>(x, bias, w, b, out);
  }
  return out;
}

template <typename T>
void bias_elu_impl(at::Tensor& x, const float* bias, int64_t members, int64_t h) {
  T* p = data<T>(x);
  const int64_t rows = x.numel() / h, per_member = rows / members;
  at::parallel_for(0, rows, std::max<int64_t>(1, 16384 / h), [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      T* xr = p + r * h;
      if (bias == nullptr) {
#pragma omp simd
        for (int64_t k = 0; k < h; ++k) xr[k] = from_float<T>(elu_f(to_float(xr[k])));
      } else {
        const float* br = bias + (r / per_member) * h;
#pragma omp simd
        for (int64_t k = 0; k < h; ++k) xr[k] = from_float<T>(elu_f(to_float(xr[k]) + br[k]));
      }
    }
  });
}

// x = ELU(x + bias) in place, computed in float32 (bf16 storage: one rounding, at the store).
// x: (..., H) float32 or bfloat16; bias: None, (H,) or (E, H) float32 for x = (E, N, H)
// (ensemble members, each with its own bias row).
void bias_elu_(at::Tensor x, const std::optional<at::Tensor>& bias) {
  check_cpu_contiguous(x, "x");
  if (x.numel() == 0) return;
  int64_t h = x.dim() == 0 ? 1 : x.size(-1), members = 1;
  const float* bp = nullptr;
  if (bias.has_value()) {
    check_float(*bias, "bias");
    TORCH_CHECK(x.dim() >= 1 && bias->size(-1) == h, "modem_planner: bias must end with x's last dim");
    members = bias->numel() / h;
    TORCH_CHECK(members == 1 || (x.dim() == 3 && x.size(0) == members),
                "modem_planner: a bias of E rows needs x of shape (E, N, H)");
    bp = bias->data_ptr<float>();
  }
  if (x.scalar_type() == at::kBFloat16) {
    bias_elu_impl<uint16_t>(x, bp, members, h);
  } else {
    TORCH_CHECK(x.scalar_type() == at::kFloat, "modem_planner: x must be float32 or bfloat16");
    bias_elu_impl<float>(x, bp, members, h);
  }
}

}  // namespace

TORCH_LIBRARY(modem_planner, m) {
  m.def("critic_hidden(Tensor a, Tensor zw, Tensor bias, Tensor w_a, Tensor ln_w, Tensor ln_b, float eps, Tensor(o!) out) -> ()");
  m.def("elu_dot(Tensor x, Tensor bias, Tensor w, float b) -> Tensor");
  m.def("bias_elu_(Tensor(x!) x, Tensor? bias) -> ()");
}

TORCH_LIBRARY_IMPL(modem_planner, CPU, m) {
  m.impl("critic_hidden", critic_hidden);
  m.impl("elu_dot", elu_dot);
  m.impl("bias_elu_", bias_elu_);
}
