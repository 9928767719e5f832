// plf.hpp: RAII wrappers of plf.h for C++17. Errors become plf::Error exceptions (a
// std::runtime_error with the library's status); a plf::Field frees itself.
//
//   plf::Field f("bunny.plf");
//   std::vector<float> rgb = f.reconstruct({4.0f, 1.0f, 2.0f});   // 3 floats per point
//
// Like the C API, a Field is immutable: its const methods may run on several threads at once.
#ifndef PLF_HPP
#define PLF_HPP

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "plf.h"

namespace plf {

/// A failed call: the library's status and message.
class Error : public std::runtime_error {
public:
    Error(plf_status status, const std::string &message)
        : std::runtime_error(message), status_(status) {}
    plf_status status() const noexcept { return status_; }

private:
    plf_status status_;
};

namespace detail {
/// Throw the error a failed call stored (and free it).
inline void check(int status, plf_error *err) {
    if (status == PLF_STATUS_OK) return;
    std::string message = err ? plf_error_message(err) : "unknown error";
    plf_status s = err ? plf_error_status(err) : static_cast<plf_status>(status);
    plf_error_free(err);
    throw Error(s, message);
}
}  // namespace detail

/// An open .plf file.
class Field {
public:
    /// Open `path`; throws plf::Error (PLF_STATUS_IO, PLF_STATUS_FORMAT, ...).
    explicit Field(const std::string &path) {
        plf_error *err = nullptr;
        detail::check(plf_field_open(path.c_str(), &field_, &err), err);
    }
    Field(const Field &) = delete;
    Field &operator=(const Field &) = delete;
    Field(Field &&other) noexcept : field_(std::exchange(other.field_, nullptr)) {}
    Field &operator=(Field &&other) noexcept {
        if (this != &other) {
            plf_field_free(field_);
            field_ = std::exchange(other.field_, nullptr);
        }
        return *this;
    }
    ~Field() { plf_field_free(field_); }

    std::size_t size() const noexcept { return plf_field_point_count(field_); }
    std::string kind() const { return plf_field_kind(field_); }
    bool is_linear() const noexcept { return plf_field_is_linear(field_) == 1; }
    /// 3 * size() floats, valid while this Field lives.
    const float *positions() const noexcept { return plf_field_positions(field_); }
    const float *normals() const noexcept { return plf_field_normals(field_); }

    /// Every point's colour for `eye` into `out` (resized to 3 * size()).
    void reconstruct(const std::array<float, 3> &eye, std::vector<float> &out, std::size_t threads = 0) const {
        out.resize(3 * size());
        plf_error *err = nullptr;
        detail::check(plf_reconstruct_all(field_, eye.data(), out.data(), out.size(), threads, &err), err);
    }
    std::vector<float> reconstruct(const std::array<float, 3> &eye, std::size_t threads = 0) const {
        std::vector<float> out;
        reconstruct(eye, out, threads);
        return out;
    }
    /// The colours of the points `indices` for `eye`: 3 floats per index.
    std::vector<float> reconstruct(const std::array<float, 3> &eye, const std::vector<std::uint32_t> &indices) const {
        std::vector<float> out(3 * indices.size());
        plf_error *err = nullptr;
        detail::check(plf_reconstruct_indices(field_, eye.data(), indices.data(), indices.size(), out.data(),
                                              out.size(), &err),
                      err);
        return out;
    }
    const plf_field *get() const noexcept { return field_; }

private:
    plf_field *field_ = nullptr;
};

}  // namespace plf

#endif  // PLF_HPP
