// The C example through the C++ wrapper (plf.hpp): open, reconstruct, write raw float32, and
// check that the indexed call agrees with the batch call and that a bad file throws.
//
//   reconstruct_cpp FIELD.plf X Y Z OUT.f32
//
// Build: c++ -std=c++17 -Wall -Wextra -Ibindings/c/include bindings/c/examples/reconstruct.cpp
//        target/release/libplf_capi.a -lpthread -ldl -lm -o reconstruct_cpp
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>

#include "plf.hpp"

int main(int argc, char **argv) {
    if (argc < 6) {
        std::cerr << "usage: " << argv[0] << " FIELD.plf X Y Z OUT.f32\n";
        return 2;
    }
    try {
        plf::Field field(argv[1]);
        std::array<float, 3> eye{std::strtof(argv[2], nullptr), std::strtof(argv[3], nullptr),
                                 std::strtof(argv[4], nullptr)};
        std::vector<float> rgb = field.reconstruct(eye);
        std::vector<std::uint32_t> some{0, static_cast<std::uint32_t>(field.size() - 1)};
        std::vector<float> picked = field.reconstruct(eye, some);
        for (std::size_t k = 0; k < some.size(); ++k)
            for (int c = 0; c < 3; ++c)
                if (picked[3 * k + c] != rgb[3 * some[k] + c]) {
                    std::cerr << "indexed and batch colours differ at point " << some[k] << "\n";
                    return 1;
                }
        std::ofstream(argv[5], std::ios::binary)
            .write(reinterpret_cast<const char *>(rgb.data()), static_cast<std::streamsize>(rgb.size() * sizeof(float)));
        std::cout << field.kind() << " field, " << field.size() << " points\n";
        try {
            plf::Field missing("/nonexistent/field.plf");
            std::cerr << "opening a missing file did not throw\n";
            return 1;
        } catch (const plf::Error &e) {
            if (e.status() != PLF_STATUS_IO) return 1;
        }
    } catch (const plf::Error &e) {
        std::cerr << "error " << e.status() << ": " << e.what() << "\n";
        return 1;
    }
    return 0;
}
