// Constitutive-model parameters from a file: the [parameters] table of a TOML file or the "parameters" object of a
// JSON file (the model_fit.json that scripts/fit_model.py writes). Names are those of analysis::model_parameters().
#pragma once

#include <string>

#include "analysis/ConstitutiveModel.hpp"

namespace rheodem::io {

/// Reads PATH onto base and returns the result. JSON when the first non-blank character is '{', TOML otherwise. A
/// value is a number, or (JSON) an object whose "value" is a number. Other top-level keys are ignored; an unknown
/// parameter name, a value that is not a number, a missing parameters table or unreadable text throw SceneError
/// naming the file. The result is not validated (analysis::validate does that once every source is applied).
analysis::ModelParams read_model_params(const std::string& path, analysis::ModelParams base = {});

/// Sets the parameter called name ('-' or '_' between words); throws SceneError("where: unknown model parameter ...").
void set_model_param(analysis::ModelParams& params, const std::string& name, double value, const std::string& where);

/// The parameter names, comma separated (for messages).
std::string model_param_names();

}  // namespace rheodem::io
