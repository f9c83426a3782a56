// The recurrence of topicutils.models.nn.recurrent.unroll and the backward pass of its _Unrolled,
// each step's element-wise work done in one pass over the units instead of a dozen tensor
// operations (topicutils/models/nn/fused_recurrent.py builds and loads it; a test holds it equal to
// the Python loop). The matrix products stay with ATen (at::bmm). The same library holds
// the stacked networks' Adam step and whole training steps (train_step, mlp_train_step).
//
// Layouts (all contiguous floats): projected (m, steps, batch, gates, width); w_state
// (m, width, gates*width); inner (m, width), GRU only; state_mask (m, batch, width) or an
// empty tensor. Gate order is PyTorch's: LSTM i, f, g, o; GRU r, z, n.

#include <ATen/ATen.h>
#include <torch/library.h>

#include <cstdint>
#include <utility>
#include <vector>

namespace {

// exp in plain arithmetic (Cephes' expf: a degree-5 polynomial on a range reduced by
// powers of two), so that the compiler vectorises the loops that call it, which it cannot
// do with the library's std::exp; within a few ulp of it over the range kept. Always
// inlined: left to its heuristics, g++ stopped inlining it once train_step grew the file,
// and the gate loops ran one value at a time instead of a vector at a time.
__attribute__((always_inline)) inline float exp_(float x) {
  x = x < -87.0f ? -87.0f : x;
  x = x > 88.0f ? 88.0f : x;
  // the nearest power of two: rounded as a positive number, truncation being its floor
  const int32_t n = static_cast<int32_t>(x * 1.44269504088896341f + 128.5f) - 128;
  const float fn = static_cast<float>(n);
  const float r = x - fn * 0.693359375f + fn * 2.12194440e-4f;  // x − n·ln 2, ln 2 in two parts
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  const float y = p * r * r + r + 1.0f;
  return y * __builtin_bit_cast(float, (n + 127) << 23);
}
__attribute__((always_inline)) inline float sigmoid(float x) { return 1.0f / (1.0f + exp_(-x)); }
__attribute__((always_inline)) inline float tanh_(float x) { return 1.0f - 2.0f / (exp_(2.0f * x) + 1.0f); }

// One row of one step's gates: the new state (and cell state) in place, and what the
// backward pass reads (kept, carried: see forward).
__attribute__((noinline)) void gru_gates(const float* __restrict p, const float* __restrict g, const float* __restrict inner,
               float* __restrict h, float* __restrict kept, float* __restrict carried, int64_t width) {
#pragma omp simd
  for (int64_t i = 0; i < width; ++i) {
    const float r = sigmoid(p[i] + g[i]);
    const float z = sigmoid(p[width + i] + g[width + i]);
    const float hn = g[2 * width + i] + inner[i];
    const float n = tanh_(p[2 * width + i] + r * hn);
    carried[i] = h[i];
    kept[i] = r;
    kept[width + i] = z;
    kept[2 * width + i] = n;
    kept[3 * width + i] = hn;
    h[i] = n + z * (h[i] - n);
  }
}

__attribute__((noinline)) void lstm_gates(const float* __restrict p, const float* __restrict g, float* __restrict c, float* __restrict h,
                float* __restrict kept, float* __restrict carried, int64_t width) {
#pragma omp simd
  for (int64_t i = 0; i < width; ++i) {
    const float ig = sigmoid(p[i] + g[i]);
    const float fg = sigmoid(p[width + i] + g[width + i]);
    const float gg = tanh_(p[2 * width + i] + g[2 * width + i]);
    const float og = sigmoid(p[3 * width + i] + g[3 * width + i]);
    const float cn = fg * c[i] + ig * gg;
    const float tc = tanh_(cn);
    carried[i] = c[i];
    carried[width + i] = tc;
    kept[i] = ig;
    kept[width + i] = fg;
    kept[2 * width + i] = gg;
    kept[3 * width + i] = og;
    c[i] = cn;
    h[i] = og * tc;
  }
}

// The last state only (m, batch, width), keeping nothing for a backward pass: member by
// member, so that one step's state and gates stay in cache however many rows there are.
at::Tensor last_state(const at::Tensor& projected, const at::Tensor& w, const at::Tensor& inner,
                      const at::Tensor& mask, bool gru) {
  const int64_t m = projected.size(0), steps = projected.size(1), batch = projected.size(2),
                gates = projected.size(3), width = projected.size(4), row = gates * width;
  const bool masking = mask.numel() > 0;
  auto opts = projected.options();
  auto h = at::zeros({m, batch, width}, opts);
  auto c = at::zeros({batch, width}, opts);
  auto q = at::empty({batch, width}, opts);
  auto gh = at::empty({batch, row}, opts);
  auto scratch = at::empty({6 * width}, opts);  // one row's kept and carried values, not kept
  const float* P = projected.data_ptr<float>();
  const float* M = masking ? mask.data_ptr<float>() : nullptr;
  const float* I = gru ? inner.data_ptr<float>() : nullptr;
  const float* G = gh.data_ptr<float>();
  float* Q = q.data_ptr<float>();
  float* S = scratch.data_ptr<float>();
  for (int64_t k = 0; k < m; ++k) {
    float* H = h.data_ptr<float>() + k * batch * width;
    float* C = c.data_ptr<float>();
    if (!gru) c.zero_();
    for (int64_t t = 0; t < steps; ++t) {
      if (masking) {
        const float* mk = M + k * batch * width;
#pragma omp simd
        for (int64_t j = 0; j < batch * width; ++j) Q[j] = H[j] * mk[j];
      } else {
        for (int64_t j = 0; j < batch * width; ++j) Q[j] = H[j];
      }
      at::mm_out(gh, q, w[k]);
      for (int64_t b = 0; b < batch; ++b) {
        const float* p = P + ((k * steps + t) * batch + b) * row;
        if (gru) {
          gru_gates(p, G + b * row, I + k * width, H + b * width, S, S + 4 * width, width);
        } else {
          lstm_gates(p, G + b * row, C + b * width, H + b * width, S, S + 4 * width, width);
        }
      }
    }
  }
  return h;
}

// Forward. Returns h (m, batch, width) and what the backward pass reads:
// masked (m, steps, batch, width), the state as it enters the gates at each step;
// kept (m, steps, batch, 4, width): GRU r, z, n, state's part of n; LSTM i, f, g, o;
// carried (m, steps, batch, slots, width): GRU (one slot) the state carried in;
// LSTM (two) the cell state carried in and tanh of the new cell state.
// With keep false, only h (the others are empty), as last_state computes it.
std::vector<at::Tensor> forward(const at::Tensor& projected, const at::Tensor& w_state, const at::Tensor& inner,
                                const at::Tensor& state_mask, bool gru, bool keep) {
  TORCH_CHECK(projected.dim() == 5 && projected.is_contiguous() && projected.scalar_type() == at::kFloat,
              "projected must be a contiguous float tensor (models, steps, batch, gates, width)");
  const int64_t m = projected.size(0), steps = projected.size(1), batch = projected.size(2),
                gates = projected.size(3), width = projected.size(4);
  TORCH_CHECK(gates == (gru ? 3 : 4), "projected has ", gates, " gate blocks");
  const bool masking = state_mask.numel() > 0;
  auto w = w_state.contiguous();
  auto in = gru ? inner.contiguous() : inner;
  auto mask = masking ? state_mask.contiguous() : state_mask;
  auto opts = projected.options();
  if (!keep) {
    auto none = at::empty({0}, opts);
    return {last_state(projected, w, in, mask, gru), none, none, none};
  }
  const int64_t slots = gru ? 1 : 2;
  auto h = at::zeros({m, batch, width}, opts);
  auto masked = at::empty({m, steps, batch, width}, opts);
  auto kept = at::empty({m, steps, batch, 4, width}, opts);
  auto carried = at::empty({m, steps, batch, slots, width}, opts);
  auto c = at::zeros({m, batch, width}, opts);
  auto gh = at::empty({m, batch, gates * width}, opts);
  const float* P = projected.data_ptr<float>();
  const float* M = masking ? mask.data_ptr<float>() : nullptr;
  const float* I = gru ? in.data_ptr<float>() : nullptr;
  float* H = h.data_ptr<float>();
  float* C = c.data_ptr<float>();
  float* Q = masked.data_ptr<float>();
  float* K = kept.data_ptr<float>();
  float* R = carried.data_ptr<float>();
  const float* G = gh.data_ptr<float>();
  const int64_t row = gates * width;
  for (int64_t t = 0; t < steps; ++t) {
    for (int64_t k = 0; k < m; ++k)
      for (int64_t b = 0; b < batch; ++b) {
        const float* hk = H + (k * batch + b) * width;
        float* q = Q + ((k * steps + t) * batch + b) * width;
        if (masking) {
          const float* mk = M + (k * batch + b) * width;
#pragma omp simd
          for (int64_t i = 0; i < width; ++i) q[i] = hk[i] * mk[i];
        } else {
          for (int64_t i = 0; i < width; ++i) q[i] = hk[i];
        }
      }
    at::bmm_out(gh, masked.select(1, t), w);
    for (int64_t k = 0; k < m; ++k)
      for (int64_t b = 0; b < batch; ++b) {
        const float* p = P + ((k * steps + t) * batch + b) * row;
        const float* g = G + (k * batch + b) * row;
        float* hk = H + (k * batch + b) * width;
        float* kk = K + ((k * steps + t) * batch + b) * 4 * width;
        float* rk = R + ((k * steps + t) * batch + b) * slots * width;
        if (gru) {
          gru_gates(p, g, I + k * width, hk, kk, rk, width);
        } else {
          lstm_gates(p, g, C + (k * batch + b) * width, hk, kk, rk, width);
        }
      }
  }
  return {h, masked, kept, carried};
}

// Backward, from the gradient dh of the last state: the gradients of projected, w_state
// and (GRU) inner, the last as (m, 1, width).
std::vector<at::Tensor> backward(const at::Tensor& dh_last, const at::Tensor& w_state, const at::Tensor& state_mask,
                                 const at::Tensor& masked, const at::Tensor& kept, const at::Tensor& carried, bool gru) {
  const int64_t m = masked.size(0), steps = masked.size(1), batch = masked.size(2), width = masked.size(3);
  const int64_t gates = gru ? 3 : 4, row = gates * width, slots = gru ? 1 : 2;
  const bool masking = state_mask.numel() > 0;
  auto opts = masked.options();
  auto w_back = w_state.transpose(1, 2).contiguous();
  auto mask = masking ? state_mask.contiguous() : state_mask;
  auto d_state = at::empty({m, steps, batch, gates, width}, opts);  // each step's gates, on the state's side
  auto d_new = gru ? at::empty({m, steps, batch, width}, opts) : at::Tensor();  // GRU: n's, on the input's side
  auto dh = dh_last.contiguous().clone();
  auto dc = at::zeros({m, batch, width}, opts);
  auto d_masked = at::empty({m, batch, width}, opts);
  float* DH = dh.data_ptr<float>();
  float* DC = dc.data_ptr<float>();
  float* DS = d_state.data_ptr<float>();
  float* DN = gru ? d_new.data_ptr<float>() : nullptr;
  const float* DM = d_masked.data_ptr<float>();
  const float* M = masking ? mask.data_ptr<float>() : nullptr;
  const float* K = kept.data_ptr<float>();
  const float* R = carried.data_ptr<float>();
  for (int64_t t = steps - 1; t >= 0; --t) {
    for (int64_t k = 0; k < m; ++k)
      for (int64_t b = 0; b < batch; ++b) {
        const int64_t at = (k * steps + t) * batch + b;
        const float* kk = K + at * 4 * width;
        const float* rk = R + at * slots * width;
        float* out = DS + at * row;
        float* dhk = DH + (k * batch + b) * width;
        if (gru) {
          float* dn_out = DN + at * width;
#pragma omp simd
          for (int64_t i = 0; i < width; ++i) {
            const float r = kk[i], z = kk[width + i], n = kk[2 * width + i], hn = kk[3 * width + i];
            const float d = dhk[i];
            const float dn = d * (1.0f - z) * (1.0f - n * n);
            out[i] = dn * hn * r * (1.0f - r);
            out[width + i] = d * (rk[i] - n) * z * (1.0f - z);
            out[2 * width + i] = dn * r;
            dn_out[i] = dn;
            dhk[i] = d * z;  // the carried part; the gates' part is added below
          }
        } else {
          float* dck = DC + (k * batch + b) * width;
#pragma omp simd
          for (int64_t i = 0; i < width; ++i) {
            const float ig = kk[i], fg = kk[width + i], gg = kk[2 * width + i], og = kk[3 * width + i];
            const float c_in = rk[i], tc = rk[width + i];
            const float d = dhk[i];
            const float dcn = dck[i] + d * og * (1.0f - tc * tc);
            out[i] = dcn * gg * ig * (1.0f - ig);
            out[width + i] = dcn * c_in * fg * (1.0f - fg);
            out[2 * width + i] = dcn * ig * (1.0f - gg * gg);
            out[3 * width + i] = d * tc * og * (1.0f - og);
            dck[i] = dcn * fg;
            dhk[i] = 0.0f;
          }
        }
      }
    at::bmm_out(d_masked, d_state.select(1, t).view({m, batch, row}), w_back);
    for (int64_t k = 0; k < m; ++k)
      for (int64_t b = 0; b < batch; ++b) {
        float* dhk = DH + (k * batch + b) * width;
        const float* dmk = DM + (k * batch + b) * width;
        if (masking) {
          const float* mk = M + (k * batch + b) * width;
#pragma omp simd
          for (int64_t i = 0; i < width; ++i) dhk[i] += dmk[i] * mk[i];
        } else {
#pragma omp simd
          for (int64_t i = 0; i < width; ++i) dhk[i] += dmk[i];
        }
      }
  }
  auto flat = d_state.view({m, steps * batch, row});
  auto d_w_state = at::bmm(masked.view({m, steps * batch, width}).transpose(1, 2), flat);
  at::Tensor d_inner = at::empty({0}, opts);
  if (gru) {  // r scales n's state part only, so n's input part differs
    d_inner = flat.narrow(2, 2 * width, width).sum(1, true);
    d_state.select(3, 2).copy_(d_new);  // the state's part is read: the buffer becomes the input's
  }
  return {d_state, d_w_state, d_inner};
}

// One Adam step of topicutils.models.nn.stacked._MaskedAdam for the members given, in two passes over
// each member's values: params[j] and grads[j] (undefined or empty: no gradient, read as
// zero) are (members, ...); first and second the moments as one (members, values) table;
// step_size and root_correction one value per member stepped. Each element is computed
// by the operations, in the order and with the single roundings, of the tensor operations
// it replaces (the fused multiply-adds of lerp and addcmul, no other contraction), and the
// square roots by ATen's own sqrt over the same table: its last few values, past the last
// full vector, come from another routine that is not always rounded alike. So the two
// agree bit for bit.
#pragma GCC push_options
#pragma GCC optimize("fp-contract=off")
void adam(const std::vector<at::Tensor>& params, const std::vector<at::Tensor>& grads, const at::Tensor& first,
          const at::Tensor& second, const at::Tensor& members, const at::Tensor& step_size,
          const at::Tensor& root_correction, double beta1, double beta2, double eps) {
  TORCH_CHECK(params.size() == grads.size(), "one gradient (or an empty tensor) per parameter");
  TORCH_CHECK(first.is_contiguous() && second.is_contiguous(), "the moments must be contiguous");
  const auto index = members.to(at::kLong).contiguous();
  const auto steps = step_size.to(at::kFloat).contiguous(), roots = root_correction.to(at::kFloat).contiguous();
  const int64_t stepped = index.numel(), total = first.size(1);
  const bool every = stepped == first.size(0);  // every member, in order (as _MaskedAdam steps them)
  const float weight = static_cast<float>(1.0 - beta1), b2 = static_cast<float>(beta2),
              rest = static_cast<float>(1.0 - beta2), e = static_cast<float>(eps);
  float* F = first.data_ptr<float>();
  float* S = second.data_ptr<float>();
  const int64_t* K = index.data_ptr<int64_t>();
  std::vector<int64_t> sizes(params.size());
  for (size_t j = 0; j < params.size(); ++j) {
    TORCH_CHECK(params[j].is_contiguous() && params[j].scalar_type() == at::kFloat, "parameter ", j,
                " must be a contiguous float tensor");
    TORCH_CHECK(!grads[j].defined() || grads[j].numel() == 0 || grads[j].is_contiguous(), "gradient ", j,
                " must be contiguous");
    sizes[j] = params[j].numel() / params[j].size(0);
  }
  for (int64_t s = 0; s < stepped; ++s) {  // the moments
    const int64_t k = K[s];
    int64_t offset = 0;
    for (size_t j = 0; j < params.size(); ++j) {
      const int64_t n = sizes[j];
      const bool has = grads[j].defined() && grads[j].numel() > 0;
      const float* g = has ? grads[j].data_ptr<float>() + k * n : nullptr;
      float* m = F + k * total + offset;
      float* v = S + k * total + offset;
#pragma omp simd
      for (int64_t i = 0; i < n; ++i) {
        const float gi = has ? g[i] : 0.0f;
        m[i] = __builtin_fmaf(weight, gi - m[i], m[i]);
        v[i] = __builtin_fmaf(rest * gi, gi, v[i] * b2);
      }
      offset += n;
    }
  }
  const auto root_v = at::sqrt(every ? second : second.index_select(0, index));  // row s: member K[s]
  const float* Q = root_v.data_ptr<float>();
  for (int64_t s = 0; s < stepped; ++s) {  // the step
    const int64_t k = K[s];
    const float size = steps.data_ptr<float>()[s], root = roots.data_ptr<float>()[s];
    int64_t offset = 0;
    for (size_t j = 0; j < params.size(); ++j) {
      const int64_t n = sizes[j];
      float* p = params[j].data_ptr<float>() + k * n;
      const float* m = F + k * total + offset;
      const float* q = Q + s * total + offset;
#pragma omp simd
      for (int64_t i = 0; i < n; ++i) p[i] = p[i] - size * m[i] / (q[i] / root + e);
      offset += n;
    }
  }
}
#pragma GCC pop_options

// One training step of a stack of LSTM or GRU layers of one hidden size with their output
// layers (topicutils.models.nn.recurrent.RecurrentStack), as topicutils.models.nn.stacked.fit_together takes it
// with autograd: the rows all_x[index] (members stepped, batch) with their dropout masks
// (input_mask (members, batch, inputs), state_mask (members, batch, width), or empty),
// classes targets (members·batch) and loss weights weight (members, batch). params are the
// stack's w_input, b_input, w_state, b_state, w_output, b_output; members the members
// stepped, or empty for every one. Returns each stepped member's loss and the gradient of
// each parameter, of its full size (zero for members not stepped). Every value is the one
// autograd gives: the same ATen operations on the same operands, in the same layouts, and
// the pieces that autograd sums with zeros (slices, an index) put in place.
// The row-weighted cross-entropy of logits (m, batch, classes), as
// torch.nn.functional.cross_entropy(reduction="none") weighted per row and summed per
// member, and its gradient as autograd gives it from the members' sum: {per_member, d_logits}.
std::pair<at::Tensor, at::Tensor> weighted_cross_entropy(const at::Tensor& logits, const at::Tensor& targets,
                                                         const at::Tensor& weight) {
  const int64_t M = logits.size(0), batch = logits.size(1), classes = logits.size(2);
  const auto flat = logits.reshape({-1, classes});
  const auto log_p = at::log_softmax(flat, 1, flat.scalar_type());
  const auto nll = at::nll_loss_forward(log_p, targets, {}, at::Reduction::None, -100);
  const auto per_member = (std::get<0>(nll).view({M, -1}) * weight).sum(1);
  const auto d_losses = weight.reshape({-1}).contiguous();  // one times each row's weight
  const auto d_log_p = at::nll_loss_backward(d_losses, log_p, targets, {}, at::Reduction::None, -100, std::get<1>(nll));
  return {per_member, at::_log_softmax_backward_data(d_log_p, log_p, 1, flat.scalar_type()).view({M, batch, classes})};
}

std::vector<at::Tensor> train_step(const at::Tensor& all_x, const at::Tensor& index, const at::Tensor& input_mask,
                                   const at::Tensor& state_mask, const at::Tensor& targets, const at::Tensor& weight,
                                   const std::vector<at::Tensor>& params, const at::Tensor& members, bool gru) {
  TORCH_CHECK(params.size() == 6, "the six parameters of a RecurrentStack");
  const bool pick = members.numel() > 0;
  const auto take = [&](const at::Tensor& p) { return pick ? p.index({members}) : p; };
  // forward, as RecurrentStack._logits (one hidden size: no padded units to mask)
  // the rows gathered step-major, (M, steps, batch, inputs), in one pass: the layout that
  // RecurrentStack._logits makes by transposing all_x[index], with the same values
  const int64_t M = index.size(0), batch = index.size(1), steps = all_x.size(1), n_in = all_x.size(2);
  const int64_t gates = params[0].size(2), width = params[0].size(3), row = gates * width;
  const auto rows = (index.unsqueeze(1) * steps + at::arange(steps, index.options()).view({1, steps, 1})).reshape({-1});
  auto x = all_x.reshape({-1, n_in}).index_select(0, rows).view({M, steps, batch, n_in});
  if (input_mask.numel() > 0) x = x * input_mask.unsqueeze(1);
  x = x.view({M, steps * batch, n_in});
  const auto w_input = take(params[0]).reshape({M, n_in, row});
  const auto b_input = take(params[1]), b_state = take(params[3]);
  const auto inner = gru ? b_state.select(1, 2).contiguous() : at::empty({0}, x.options());
  const auto bias = gru ? at::cat({b_input.narrow(1, 0, 2) + b_state.narrow(1, 0, 2), b_input.narrow(1, 2, 1)}, 1)
                        : b_input + b_state;
  auto projected = at::baddbmm(bias.reshape({M, 1, row}), x, w_input).view({M, steps, batch, gates, width});
  const auto w_state = take(params[2]).reshape({M, width, row});
  const auto mask = state_mask.numel() > 0 ? state_mask.contiguous() : state_mask;
  auto pass = forward(projected, w_state, inner, mask, gru, true);  // h, masked, kept, carried
  projected.reset();  // freed where autograd frees it, so that later buffers reuse its memory
  const auto w_output = take(params[4]);
  const auto logits = at::bmm(pass[0], w_output) + take(params[5]).unsqueeze(1);
  const auto [per_member, d_logits] = weighted_cross_entropy(logits, targets, weight);  // and backward from here
  const auto d_b_output = d_logits.sum({1}, true).squeeze(1);
  const auto d_h = d_logits.bmm(w_output.transpose(1, 2));
  const auto d_w_output = pass[0].transpose(1, 2).bmm(d_logits);
  auto through = backward(d_h, w_state, mask, pass[1], pass[2], pass[3], gru);  // projected, w_state, inner
  pass.resize(1);  // what the backward pass read
  const auto d_projected = through[0].view({M, steps * batch, row});
  const auto d_w_input = x.transpose(1, 2).bmm(d_projected);
  const auto d_bias = d_projected.sum({1}, true).view({M, gates, width});
  auto d_b_state = d_bias.clone();
  if (gru) d_b_state.select(1, 2).copy_(through[2].squeeze(1));  // n's bias on the state's side: its own gradient
  const std::vector<at::Tensor> grads = {d_w_input, d_bias, through[1], d_b_state, d_w_output, d_b_output};
  std::vector<at::Tensor> out = {per_member};
  for (size_t j = 0; j < grads.size(); ++j) {
    auto sizes = params[j].sizes().vec();
    sizes[0] = M;
    const auto grad = grads[j].reshape(sizes);
    out.push_back(pick ? at::zeros_like(params[j]).index_put_({members}, grad, true) : grad);
  }
  return out;
}

// An MLP stack's whole training step (topicutils.models.nn.mlp.MLPStack.compiled_step): the forward
// pass of MLPStack.forward (baddbmm and ReLU per layer), the row-weighted cross-entropy
// plus each member's L2 penalty (MLPStack.penalty) over its batch's row count, and the
// backward pass, with the ATen operations autograd runs for them, in its order.
std::vector<at::Tensor> mlp_train_step(const at::Tensor& all_x, const at::Tensor& index, const at::Tensor& targets,
                                       const at::Tensor& weight, const at::Tensor& count, const at::Tensor& alphas,
                                       const std::vector<at::Tensor>& weights, const std::vector<at::Tensor>& biases,
                                       const at::Tensor& members) {
  TORCH_CHECK(!weights.empty() && weights.size() == biases.size(), "an MLPStack's weights and biases, layer by layer");
  const bool pick = members.numel() > 0;
  const auto take = [&](const at::Tensor& p) { return pick ? p.index({members}) : p; };
  const size_t layers = weights.size();
  std::vector<at::Tensor> w(layers), inputs(layers);  // each layer's weights and input (a ReLU's output)
  auto h = all_x.index_select(0, index.reshape({-1})).view({index.size(0), index.size(1), all_x.size(1)});  // all_x[index]
  for (size_t i = 0; i < layers; ++i) {
    w[i] = take(weights[i]);
    inputs[i] = h;
    h = at::baddbmm(take(biases[i]).unsqueeze(1), h, w[i]);
    if (i + 1 < layers) h = at::relu(h);
  }
  const int64_t M = h.size(0);
  auto [loss, d_out] = weighted_cross_entropy(h, targets, weight);
  auto squares = at::pow(w[0], 2).sum({1, 2});  // Python's sum() of the layers' squared weights, in order
  for (size_t i = 1; i < layers; ++i) squares = squares + at::pow(w[i], 2).sum({1, 2});
  const auto half_alpha = 0.5 * take(alphas);
  const auto per_member = loss + half_alpha * squares / count;
  // backward, as autograd runs it from per_member.sum()
  const auto d_squares = (at::ones({M}, per_member.options()) / count * half_alpha).view({M, 1, 1});
  std::vector<at::Tensor> d_w(layers), d_b(layers);
  for (size_t i = layers; i-- > 0;) {
    d_b[i] = d_out.sum({1}, true).squeeze(1);
    d_w[i] = inputs[i].transpose(1, 2).bmm(d_out) + d_squares * (2.0 * w[i].pow(1.0));  // the loss's and the penalty's
    if (i > 0) d_out = at::threshold_backward(d_out.bmm(w[i].transpose(1, 2)), inputs[i], 0);
  }
  std::vector<at::Tensor> out = {per_member};
  const auto place = [&](const at::Tensor& p, const at::Tensor& grad) {
    return pick ? at::zeros_like(p).index_put_({members}, grad, true) : grad;
  };
  for (size_t i = 0; i < layers; ++i) out.push_back(place(weights[i], d_w[i]));
  for (size_t i = 0; i < layers; ++i) out.push_back(place(biases[i], d_b[i]));
  return out;
}

}  // namespace

TORCH_LIBRARY(topicutils_fused, library) {
  library.def("forward", &forward);
  library.def("backward", &backward);
  library.def("adam", &adam);
  library.def("train_step", &train_step);
  library.def("mlp_train_step", &mlp_train_step);
}
