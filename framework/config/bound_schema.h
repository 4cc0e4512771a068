#pragma once
// Parameters bound to the members they fill, as ns-3 binds an attribute to a member through its
// accessor: one line per parameter gives its key, the member, its help and its allowed values,
// and its default is the member's initial value in a default-constructed Config. A parameter is
// therefore written once: schema() is what validation, `marl list` and each run's config.toml
// see, and fill() sets every bound member from validated Params. A config's from_params keeps
// only what spans several keys (cross-checks, derived values).
//
//   const BoundSchema<DqnConfig>& dqn_parameters() {
//     static const BoundSchema<DqnConfig> bound = [] {
//       BoundSchema<DqnConfig> s;
//       s.bind("gamma", &DqnConfig::gamma, "discount factor").range(0, 1);
//       s.bind("replay.alpha", [](DqnConfig& c) -> auto& { return c.per.alpha; }, "PER exponent");
//       s.bind_choice("loss", &DqnConfig::loss, {{"mse", LossKind::Mse}, {"huber", LossKind::Huber}}, "TD loss");
//       return s;
//     }();
//     return bound;
//   }

#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "framework/config/params.h"

namespace marl::config {

// How a member type is declared and read back. Specialise it next to a type of your own (a
// 3-vector, say) to bind members of that type:
//   static ParamSpec declare(std::string key, const T& default_value, std::string help);
//   static T read(const Params& params, const std::string& key);
template <typename T, typename Enable = void>
struct ParamTraits;

template <>
struct ParamTraits<bool> {
  static ParamSpec declare(std::string key, bool value, std::string help) {
    return param_bool(std::move(key), value, std::move(help));
  }
  static bool read(const Params& params, const std::string& key) { return params.get_bool(key); }
};

template <typename T>
struct ParamTraits<T, std::enable_if_t<std::is_integral_v<T> && !std::is_same_v<T, bool>>> {
  static ParamSpec declare(std::string key, T value, std::string help) {
    return param_int(std::move(key), static_cast<std::int64_t>(value), std::move(help));
  }
  static T read(const Params& params, const std::string& key) { return static_cast<T>(params.get_int(key)); }
};

template <>
struct ParamTraits<double> {
  static ParamSpec declare(std::string key, double value, std::string help) {
    return param_real(std::move(key), value, std::move(help));
  }
  static double read(const Params& params, const std::string& key) { return params.get_real(key); }
};

template <>
struct ParamTraits<std::string> {
  static ParamSpec declare(std::string key, const std::string& value, std::string help) {
    return param_string(std::move(key), value, std::move(help));
  }
  static std::string read(const Params& params, const std::string& key) { return params.get_string(key); }
};

// An integer or "auto" (std::nullopt).
template <typename T>
struct ParamTraits<std::optional<T>, std::enable_if_t<std::is_integral_v<T>>> {
  static ParamSpec declare(std::string key, const std::optional<T>& value, std::string help) {
    ParamSpec spec = param_int_or_auto(std::move(key), std::move(help));
    if (value) spec.default_value.data = static_cast<std::int64_t>(*value);
    return spec;
  }
  static std::optional<T> read(const Params& params, const std::string& key) {
    const Value& value = params.value(key);
    if (value.is_string()) return std::nullopt;  // "auto"
    return static_cast<T>(value.as_int());
  }
};

template <typename T>
struct ParamTraits<std::vector<T>, std::enable_if_t<std::is_integral_v<T> && !std::is_same_v<T, bool>>> {
  static ParamSpec declare(std::string key, const std::vector<T>& value, std::string help) {
    return param_int_list(std::move(key), std::vector<std::int64_t>(value.begin(), value.end()), std::move(help));
  }
  static std::vector<T> read(const Params& params, const std::string& key) {
    const auto values = params.get_int_list(key);
    std::vector<T> result;
    for (const auto value : values) result.push_back(static_cast<T>(value));
    return result;
  }
};

template <>
struct ParamTraits<std::vector<double>> {
  static ParamSpec declare(std::string key, const std::vector<double>& value, std::string help) {
    return param_real_list(std::move(key), value, std::move(help));
  }
  static std::vector<double> read(const Params& params, const std::string& key) { return params.get_real_list(key); }
};

// A fixed-length list: declared with its length, so a list of another length is refused.
template <std::size_t N>
struct ParamTraits<std::array<double, N>> {
  static ParamSpec declare(std::string key, const std::array<double, N>& value, std::string help) {
    return param_real_list(std::move(key), std::vector<double>(value.begin(), value.end()), std::move(help))
        .with_length(N);
  }
  static std::array<double, N> read(const Params& params, const std::string& key) {
    const auto values = params.get_real_list(key);
    std::array<double, N> result{};
    for (std::size_t i = 0; i < N && i < values.size(); ++i) result[i] = values[i];
    return result;
  }
};

template <>
struct ParamTraits<std::vector<std::string>> {
  static ParamSpec declare(std::string key, const std::vector<std::string>& value, std::string help) {
    return param_string_list(std::move(key), value, std::move(help));
  }
  static std::vector<std::string> read(const Params& params, const std::string& key) {
    return params.get_string_list(key);
  }
};

template <>
struct ParamTraits<std::vector<std::vector<double>>> {
  static ParamSpec declare(std::string key, const std::vector<std::vector<double>>& value, std::string help) {
    return param_real_matrix(std::move(key), value, std::move(help));
  }
  static std::vector<std::vector<double>> read(const Params& params, const std::string& key) {
    return params.get_real_matrix(key);
  }
};

template <typename Config>
class BoundSchema {
 public:
  // The type of the member that `Member` (a pointer to member or an accessor) reaches.
  template <typename Member>
  using MemberType = std::remove_cvref_t<std::invoke_result_t<Member, Config&>>;

  // Binds `key` to the member `member` reaches: a pointer to a data member (&Config::gamma) or
  // a callable Config& -> T& ([](Config& c) -> auto& { return c.per.alpha; }). Returns the
  // declaration so that its allowed values can be added (.range(0, 1), .one_of({...})).
  template <typename Member>
  ParamSpec& bind(std::string key, Member member, std::string help) {
    using T = MemberType<Member>;
    Config defaults{};
    specs_.push_back(ParamTraits<T>::declare(key, std::invoke(member, defaults), std::move(help)));
    fills_.push_back([member, key](const Params& params, Config& config) {
      std::invoke(member, config) = ParamTraits<T>::read(params, key);
    });
    return specs_.back();
  }

  // Binds `key` to an enumeration written as one of the names in `choices`; its default is the
  // name of the member's initial value, which must be among them.
  template <typename Member>
  ParamSpec& bind_choice(std::string key, Member member, std::vector<std::pair<std::string, MemberType<Member>>> choices,
                         std::string help) {
    using Enum = MemberType<Member>;
    Config defaults{};
    const Enum initial = std::invoke(member, defaults);
    std::vector<std::string> names;
    std::string default_name;
    for (const auto& [name, value] : choices) {
      names.push_back(name);
      if (value == initial && default_name.empty()) default_name = name;
    }
    if (default_name.empty())
      throw std::logic_error("bind_choice(" + key + "): the member's initial value is none of the choices");
    specs_.push_back(param_string(key, default_name, std::move(help)).one_of(names));
    fills_.push_back([member, key, choices = std::move(choices)](const Params& params, Config& config) {
      const std::string& name = params.get_string(key);
      for (const auto& [choice, value] : choices)
        if (choice == name) std::invoke(member, config) = value;
    });
    return specs_.back();
  }

  // Binds `key` to a list of structs, each written as a TOML table ([[key]]) whose fields
  // `fields` binds.
  template <typename Member, typename Entry>
  ParamSpec& bind_table_list(std::string key, Member member, const BoundSchema<Entry>& fields, std::string help) {
    static_assert(std::is_same_v<std::remove_cvref_t<std::invoke_result_t<Member, Config&>>, std::vector<Entry>>,
                  "bind_table_list: the member must be a std::vector of the fields' struct");
    specs_.push_back(param_table_list(key, fields.schema(), std::move(help)));
    fills_.push_back([member, key, fields](const Params& params, Config& config) {
      auto& entries = std::invoke(member, config);
      entries.clear();
      for (const Params& table : params.get_table_list(key)) entries.push_back(fields.make(table));
    });
    return specs_.back();
  }

  // A parameter that fills no member by itself (its value is derived in from_params, or read
  // by another component): declared here all the same, so that it is validated and listed.
  ParamSpec& declare(ParamSpec spec) {
    specs_.push_back(std::move(spec));
    return specs_.back();
  }

  Schema schema() const { return Schema(specs_.begin(), specs_.end()); }

  // Sets every bound member of `config` from `params` (validated against schema()).
  void fill(const Params& params, Config& config) const {
    for (const auto& fill_one : fills_) fill_one(params, config);
  }
  Config make(const Params& params) const {
    Config config{};
    fill(params, config);
    return config;
  }

 private:
  std::deque<ParamSpec> specs_;  // a deque: bind() hands out references that later binds keep valid
  std::vector<std::function<void(const Params&, Config&)>> fills_;
};

}  // namespace marl::config
