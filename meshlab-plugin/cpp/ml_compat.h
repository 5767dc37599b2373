// Thin compatibility layer between the two MeshLab plugin APIs the plugin is
// built for, so filter_plantscan.{h,cpp} is one source:
//
//   PLANTSCAN_ML_API == 2025  MeshLab 2022.02 .. 2025.07: FilterPlugin,
//                             const QAction*, initParameterList returning the
//                             list, applyFilter returning output values and
//                             reporting errors by throwing MLException.
//   PLANTSCAN_ML_API == 2020  MeshLab 2020.09 (Debian 12): MeshFilterInterface,
//                             QAction*, initParameterSet filling a list,
//                             applyFilter returning bool + errorMessage.
//
// Everything below the macros is written against the 2025 spelling.
#pragma once

#include <map>
#include <string>

#include <QVariant>

#ifndef PLANTSCAN_ML_API
#error "PLANTSCAN_ML_API must be 2020 or 2025 (set by meshlab-plugin/CMakeLists.txt)"
#endif

#if PLANTSCAN_ML_API >= 2022
#include <common/plugins/interfaces/filter_plugin.h>
#include <common/mlexception.h>
#define PS_PLUGIN_IID FILTER_PLUGIN_IID
#define PS_PLUGIN_INTERFACE FilterPlugin
namespace psml {
using Base = FilterPlugin;
using Id = MeshLabPlugin::ActionIDType;
using Arity = FilterPlugin::FilterArity;
using Action = const QAction;
inline void log(const Base& p, const std::string& s) { p.log(s); }
inline void updateBoxAndNormals(MeshModel& m) { m.updateBoxAndNormals(); }
}  // namespace psml
#else
#include <common/interfaces.h>
#include <common/mlexception.h>
#define PS_PLUGIN_IID MESH_FILTER_INTERFACE_IID
#define PS_PLUGIN_INTERFACE MeshFilterInterface
namespace psml {
using Base = MeshFilterInterface;
using Id = MeshCommonInterface::FilterIDType;
using Arity = MeshFilterInterface::FILTER_ARITY;
using Action = QAction;
inline void log(Base& p, const std::string& s) { p.Log(s); }
inline void updateBoxAndNormals(MeshModel& m) { m.UpdateBoxAndNormals(); }
}  // namespace psml
#endif

namespace psml {
// Output values of a filter: returned to pymeshlab by the 2025 API, logged
// only by the 2020 one (which has no output values).
using Outputs = std::map<std::string, QVariant>;
}  // namespace psml
