#pragma once
// Tensor: a shared handle to a contiguous float32 array of rank 0..4, NCHW for images.
//
// Copies of a Tensor share storage (like torch.Tensor). A tensor that requires grad gets a
// gradient buffer of the same shape, allocated zero-filled on first use by backward.
#include <Eigen/Core>

#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>


namespace roadfuse::nn {

using Shape = std::vector<int64_t>;

int64_t numel_of(const Shape& shape);
std::string shape_str(const Shape& shape);  // "[4, 3, 128, 416]"

// An owned, aligned float buffer.
class Buffer {
 public:
  Buffer() = default;
  explicit Buffer(std::size_t n);
  ~Buffer();
  Buffer(Buffer&& other) noexcept;
  Buffer& operator=(Buffer&& other) noexcept;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  float* data() { return ptr_; }
  const float* data() const { return ptr_; }
  std::size_t size() const { return n_; }
  bool empty() const { return ptr_ == nullptr; }
  void reset();

 private:
  float* ptr_ = nullptr;
  std::size_t n_ = 0;
};

struct TensorImpl {
  Shape shape;
  Buffer data;
  Buffer grad;  // empty until a gradient flows here
  bool requires_grad = false;
};

using VecMap = Eigen::Map<Eigen::VectorXf, Eigen::Aligned64>;
using ConstVecMap = Eigen::Map<const Eigen::VectorXf, Eigen::Aligned64>;

class Tensor {
 public:
  Tensor() = default;

  // Factories. `empty` leaves the values uninitialised.
  static Tensor empty(const Shape& shape, bool requires_grad = false);
  static Tensor zeros(const Shape& shape, bool requires_grad = false);
  static Tensor ones(const Shape& shape, bool requires_grad = false);
  static Tensor full(const Shape& shape, float value, bool requires_grad = false);
  static Tensor from_vector(const Shape& shape, const std::vector<float>& values,
                            bool requires_grad = false);
  static Tensor scalar(float value, bool requires_grad = false);

  bool defined() const { return impl_ != nullptr; }
  const Shape& shape() const;
  int rank() const { return static_cast<int>(shape().size()); }
  int64_t size(int dim) const;  // negative dims count from the end
  int64_t numel() const;

  float* data();
  const float* data() const;
  VecMap vec();
  ConstVecMap vec() const;
  float item() const;                // the single value of a one-element tensor
  float at(std::initializer_list<int64_t> index) const;
  std::vector<float> to_vector() const;

  bool requires_grad() const;
  Tensor& set_requires_grad(bool on);
  bool has_grad() const;
  float* grad();              // allocates a zero-filled gradient if there is none yet
  const float* grad() const;  // nullptr when there is none
  Tensor grad_tensor() const; // a copy of the gradient as a tensor (zeros if none)
  void zero_grad();           // drops the gradient buffer

  // Runs backward from this scalar through the recorded tape (see autograd.h).
  void backward() const;

  Tensor clone() const;   // deep copy of values, no grad, not on the tape
  Tensor detach() const;  // a copy of the values, off the tape, never requires grad
  Tensor reshape(const Shape& shape) const;  // a copy with a new shape, differentiable
  void copy_from(const Tensor& src);         // values only; shapes must match in numel
  void fill(float value);

  TensorImpl* impl() const { return impl_.get(); }
  const std::shared_ptr<TensorImpl>& impl_ptr() const { return impl_; }
  bool same_as(const Tensor& other) const { return impl_ == other.impl_; }

 private:
  explicit Tensor(std::shared_ptr<TensorImpl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<TensorImpl> impl_;
};

}  // namespace roadfuse::nn
