// JSON encodings of Eigen values shared by the commands' outputs.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace vbif::cli {

// A matrix as an array of rows.
inline nlohmann::json JsonRows(const Eigen::MatrixXd& m) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index j = 0; j < m.cols(); ++j) row.push_back(m(i, j));
    a.push_back(row);
  }
  return a;
}

// Complex numbers (eigenvalues) as [re, im] pairs.
inline nlohmann::json JsonComplexes(const Eigen::VectorXcd& z) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < z.size(); ++i) a.push_back({z[i].real(), z[i].imag()});
  return a;
}

}  // namespace vbif::cli
