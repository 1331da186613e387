#include "nn/tensor.h"

#include <algorithm>
#include <cstring>
#include <sstream>
#include <stdexcept>

#include "nn/allocator.h"
#include "nn/autograd.h"
#include "nn/threads.h"

namespace roadfuse::nn {

int64_t numel_of(const Shape& shape) {
  int64_t n = 1;
  for (int64_t d : shape) {
    if (d < 0) throw std::invalid_argument("negative dimension in shape " + shape_str(shape));
    n *= d;
  }
  return n;
}

std::string shape_str(const Shape& shape) {
  std::ostringstream os;
  os << '[';
  for (std::size_t i = 0; i < shape.size(); ++i) os << (i ? ", " : "") << shape[i];
  os << ']';
  return os.str();
}

Buffer::Buffer(std::size_t n) : ptr_(alloc_floats(n)), n_(n) {}
Buffer::~Buffer() { reset(); }
Buffer::Buffer(Buffer&& other) noexcept : ptr_(other.ptr_), n_(other.n_) {
  other.ptr_ = nullptr;
  other.n_ = 0;
}
Buffer& Buffer::operator=(Buffer&& other) noexcept {
  if (this != &other) {
    reset();
    std::swap(ptr_, other.ptr_);
    std::swap(n_, other.n_);
  }
  return *this;
}
void Buffer::reset() {
  free_floats(ptr_, n_);
  ptr_ = nullptr;
  n_ = 0;
}

Tensor Tensor::empty(const Shape& shape, bool requires_grad) {
  if (shape.size() > 4)
    throw std::invalid_argument("tensor rank is at most 4, got shape " + shape_str(shape));
  auto impl = std::make_shared<TensorImpl>();
  impl->shape = shape;
  impl->data = Buffer(static_cast<std::size_t>(numel_of(shape)));
  impl->requires_grad = requires_grad;
  return Tensor(std::move(impl));
}

Tensor Tensor::zeros(const Shape& shape, bool requires_grad) {
  return full(shape, 0.0f, requires_grad);
}
Tensor Tensor::ones(const Shape& shape, bool requires_grad) {
  return full(shape, 1.0f, requires_grad);
}
Tensor Tensor::full(const Shape& shape, float value, bool requires_grad) {
  Tensor t = empty(shape, requires_grad);
  t.fill(value);
  return t;
}
Tensor Tensor::from_vector(const Shape& shape, const std::vector<float>& values,
                           bool requires_grad) {
  if (static_cast<int64_t>(values.size()) != numel_of(shape))
    throw std::invalid_argument("from_vector: " + std::to_string(values.size()) +
                                " values for shape " + shape_str(shape));
  Tensor t = empty(shape, requires_grad);
  std::copy(values.begin(), values.end(), t.data());
  return t;
}
Tensor Tensor::scalar(float value, bool requires_grad) { return full({}, value, requires_grad); }

const Shape& Tensor::shape() const {
  if (!impl_) throw std::logic_error("shape() of an undefined tensor");
  return impl_->shape;
}

int64_t Tensor::size(int dim) const {
  const int r = rank();
  const int d = dim < 0 ? dim + r : dim;
  if (d < 0 || d >= r)
    throw std::out_of_range("size(" + std::to_string(dim) + ") of shape " + shape_str(shape()));
  return impl_->shape[static_cast<std::size_t>(d)];
}

int64_t Tensor::numel() const { return impl_ ? static_cast<int64_t>(impl_->data.size()) : 0; }

float* Tensor::data() { return impl_->data.data(); }
const float* Tensor::data() const { return impl_->data.data(); }
VecMap Tensor::vec() { return VecMap(data(), numel()); }
ConstVecMap Tensor::vec() const { return ConstVecMap(data(), numel()); }

float Tensor::item() const {
  if (numel() != 1) throw std::invalid_argument("item() of shape " + shape_str(shape()));
  return data()[0];
}

float Tensor::at(std::initializer_list<int64_t> index) const {
  if (static_cast<int>(index.size()) != rank())
    throw std::invalid_argument("at(): index rank differs from shape " + shape_str(shape()));
  int64_t offset = 0;
  int i = 0;
  for (int64_t v : index) {
    const int64_t d = impl_->shape[static_cast<std::size_t>(i++)];
    if (v < 0 || v >= d) throw std::out_of_range("at(): index out of range of " + shape_str(shape()));
    offset = offset * d + v;
  }
  return data()[offset];
}

std::vector<float> Tensor::to_vector() const { return {data(), data() + numel()}; }

bool Tensor::requires_grad() const { return impl_ && impl_->requires_grad; }
Tensor& Tensor::set_requires_grad(bool on) {
  impl_->requires_grad = on;
  return *this;
}
bool Tensor::has_grad() const { return impl_ && !impl_->grad.empty(); }

float* Tensor::grad() {
  if (impl_->grad.empty()) {
    impl_->grad = Buffer(impl_->data.size());
    float* g = impl_->grad.data();
    const auto n = static_cast<int64_t>(impl_->grad.size());
    // Zero-filling a map-sized gradient is memory-bound: both threads' bandwidth helps.
    const int64_t chunk = int64_t{1} << 16;
    const int threads = threads_for(n, kParallelCopy);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (int64_t begin = 0; begin < n; begin += chunk)
      std::fill_n(g + begin, std::min(chunk, n - begin), 0.0f);
  }
  return impl_->grad.data();
}
const float* Tensor::grad() const { return impl_->grad.empty() ? nullptr : impl_->grad.data(); }

Tensor Tensor::grad_tensor() const {
  Tensor g = zeros(shape());
  if (has_grad()) std::copy_n(impl_->grad.data(), numel(), g.data());
  return g;
}

void Tensor::zero_grad() { impl_->grad.reset(); }

void Tensor::backward() const { autograd::backward(*this); }

Tensor Tensor::clone() const {
  Tensor t = empty(shape());
  std::copy_n(data(), numel(), t.data());
  return t;
}

Tensor Tensor::detach() const {
  auto impl = std::make_shared<TensorImpl>();
  impl->shape = impl_->shape;
  impl->data = Buffer(impl_->data.size());
  std::copy_n(impl_->data.data(), impl_->data.size(), impl->data.data());
  return Tensor(std::move(impl));
}

Tensor Tensor::reshape(const Shape& new_shape) const {
  if (numel_of(new_shape) != numel())
    throw std::invalid_argument("reshape " + shape_str(shape()) + " to " + shape_str(new_shape));
  Tensor out = empty(new_shape);
  std::copy_n(data(), numel(), out.data());
  if (autograd::should_record({this})) {
    Tensor in = *this;
    autograd::record(out, [in, out]() mutable {
      VecMap(in.grad(), in.numel()) += ConstVecMap(out.grad(), out.numel());
    });
  }
  return out;
}

void Tensor::copy_from(const Tensor& src) {
  if (src.numel() != numel())
    throw std::invalid_argument("copy_from: " + shape_str(src.shape()) + " into " +
                                shape_str(shape()));
  std::copy_n(src.data(), numel(), data());
}

void Tensor::fill(float value) { std::fill_n(data(), numel(), value); }

}  // namespace roadfuse::nn
