// plantscan's MeshLab filter plugin: plant cleaning, stem/leaf
// segmentation, trait measurement and leaf meshes, computed by the Rust core through
// the cxx bridge (meshlab-plugin/src/lib.rs). One source for both plugin
// APIs; see ml_compat.h.
#pragma once

#include <QObject>

#include "ml_compat.h"

class FilterPlantscanPlugin : public QObject, public PS_PLUGIN_INTERFACE
{
	Q_OBJECT
	MESHLAB_PLUGIN_IID_EXPORTER(PS_PLUGIN_IID)
	Q_INTERFACES(PS_PLUGIN_INTERFACE)

public:
	enum { FP_PLANT_CLEAN, FP_PLANT_SEGMENT, FP_PLANT_TRAITS, FP_PLANT_LEAF_MESHES };

	FilterPlantscanPlugin();

	QString pluginName() const override;
	QString filterName(psml::Id filter) const override;
	QString filterInfo(psml::Id filter) const override;
	int getPreConditions(psml::Action*) const override;
	int postCondition(psml::Action*) const override;
	psml::Arity filterArity(psml::Action*) const override;

#if PLANTSCAN_ML_API >= 2022
	QString pythonFilterName(psml::Id filter) const override;
	FilterClass getClass(const QAction* a) const override;
	RichParameterList initParameterList(const QAction* a, const MeshModel& m) override;
	std::map<std::string, QVariant> applyFilter(
		const QAction* a,
		const RichParameterList& par,
		MeshDocument& md,
		unsigned int& postConditionMask,
		vcg::CallBackPos* cb) override;
#else
	QString pythonFilterName(psml::Id filter) const;
	FilterClass getClass(QAction* a) override;
	void initParameterSet(QAction* a, MeshModel& m, RichParameterList& par) override;
	bool applyFilter(QAction* a, MeshDocument& md, const RichParameterList& par, vcg::CallBackPos* cb)
		override;
#endif

private:
	// The API-independent parts.
	void addParameters(psml::Id id, const MeshModel& m, RichParameterList& par) const;
	psml::Outputs run(
		psml::Id id,
		const RichParameterList& par,
		MeshDocument& md,
		unsigned int& postConditionMask,
		vcg::CallBackPos* cb);
	void say(const std::string& s);
};
