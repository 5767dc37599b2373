// plantscan MeshLab filters. The layer is copied into flat arrays, the Rust
// core does the work (meshlab-plugin/src/lib.rs), the plain result is
// written back. Errors (and Rust panics, which the Rust side catches) come
// back as rust::Error and leave as MLException, which MeshLab shows and
// pymeshlab raises as a Python exception: nothing unwinds across the bridge
// and no error aborts the host.
#include "filter_plantscan.h"

#include <cmath>
#include <new>
#include <vector>

#include <QStringList>

#include "rust/cxx.h"
#include "plantscan-meshlab/src/lib.rs.h"

#if PLANTSCAN_ML_API >= 2022
#include <Eigen/Core>
#endif

namespace {

QString u8(const std::string& s) { return QString::fromUtf8(s.data(), int(s.size())); }
QString u8(const rust::String& s) { return QString::fromUtf8(s.data(), int(s.size())); }

void progress(vcg::CallBackPos* cb, int pos, const char* what)
{
	if (cb != nullptr)
		cb(pos, what);
}

// The live vertices of a layer as flat arrays, with the vertex of each point.
struct FlatLayer
{
	std::vector<double> positions;
	std::vector<float> colors;
	std::vector<double> normals;
	std::vector<CMeshO::VertexPointer> verts;
};

FlatLayer flatten(MeshModel& m)
{
	const bool hasColor = m.hasDataMask(MeshModel::MM_VERTCOLOR);
	const bool hasNormal = m.hasDataMask(MeshModel::MM_VERTNORMAL);
	FlatLayer f;
	const size_t n = size_t(m.cm.vn);
	f.positions.reserve(3 * n);
	f.verts.reserve(n);
	if (hasColor)
		f.colors.reserve(3 * n);
	if (hasNormal)
		f.normals.reserve(3 * n);
	for (auto& v : m.cm.vert) {
		if (v.IsD())
			continue;
		f.verts.push_back(&v);
		for (int k = 0; k < 3; ++k)
			f.positions.push_back(double(v.P()[k]));
		if (hasColor)
			for (int k = 0; k < 3; ++k)
				f.colors.push_back(float(v.C()[k]) / 255.0f);
		if (hasNormal)
			for (int k = 0; k < 3; ++k)
				f.normals.push_back(double(v.N()[k]));
	}
	if (f.verts.empty())
		throw MLException(
			"plantscan: layer \"" + m.label() +
			"\" has no vertices (an empty mesh or point cloud); load a plant point cloud first");
	return f;
}

template <class T>
rust::Slice<const T> slice(const std::vector<T>& v)
{
	return rust::Slice<const T>(v.data(), v.size());
}

// Index of a vertex in its container. Attribute values are always accessed
// by index: a handle's pointer access (h[v]) subtracts the address of the
// container the attribute was created for, which is stale for attributes
// pymeshlab created on a Mesh before copying it into the MeshSet
// (ms.add_mesh), and reading through it crashes the host.
size_t vertexIndex(const CMeshO& cm, const CMeshO::VertexType* v)
{
	return size_t(v - &cm.vert[0]);
}

// A per-vertex Scalarm attribute called `name`, replacing one of another type.
CMeshO::PerVertexAttributeHandle<Scalarm> scalarAttribute(CMeshO& cm, const char* name)
{
	auto h = vcg::tri::Allocator<CMeshO>::FindPerVertexAttribute<Scalarm>(cm, name);
	if (vcg::tri::Allocator<CMeshO>::IsValidHandle(cm, h))
		return h;
	vcg::tri::Allocator<CMeshO>::DeletePerVertexAttribute(cm, name);
	return vcg::tri::Allocator<CMeshO>::AddPerVertexAttribute<Scalarm>(cm, name);
}

void setPointFromResult(CMeshO::VertexType& v, const plantscan_ml::CleanResult& r, size_t i)
{
	v.P() = Point3m(
		Scalarm(r.positions[3 * i]), Scalarm(r.positions[3 * i + 1]), Scalarm(r.positions[3 * i + 2]));
	if (r.colors.size() == r.positions.size())
		v.C() = vcg::Color4b(
			(unsigned char) std::lround(r.colors[3 * i] * 255.0f),
			(unsigned char) std::lround(r.colors[3 * i + 1] * 255.0f),
			(unsigned char) std::lround(r.colors[3 * i + 2] * 255.0f),
			255);
}

// The cleaned cloud as a new layer: the kept vertices of `m` (all their
// attributes), at the positions (and colours) the cleaner returned.
//
// 2025 API: the host's own code copies the layer (MeshDocument::addNewMesh
// (const CMeshO&), compiled into its libmeshlab-common), skipping vertices
// marked deleted for the copy only, so every attribute of the kept vertices
// comes along and the plugin never resizes a host mesh container with
// inline vcglib code compiled against headers that may differ from the
// ones the host was built from (a precaution: the pymeshlab wheel's vcglib
// revision is not published with it).
// 2020 API: Debian's headers are the ones its meshlab was built from.
MeshModel* addCleanedLayer(
	MeshDocument& md, MeshModel& m, const FlatLayer& f, const plantscan_ml::CleanResult& r)
{
	const size_t n = r.source.size();
	const QString label = m.label() + " (plant)";
#if PLANTSCAN_ML_API >= 2022
	// rank[k] = position of input point k among the kept ones (input order)
	std::vector<int64_t> rank(f.verts.size(), -1);
	for (size_t i = 0; i < n; ++i)
		rank[r.source[i]] = 0;
	int64_t next = 0;
	for (auto& k : rank)
		if (k == 0)
			k = next++;
	// mark the others deleted (and the faces using them), copy, unmark
	std::vector<CMeshO::VertexPointer> marked;
	std::vector<CMeshO::FacePointer> markedFaces;
	for (size_t k = 0; k < f.verts.size(); ++k)
		if (rank[k] < 0) {
			f.verts[k]->SetD();
			marked.push_back(f.verts[k]);
		}
	for (auto& fc : m.cm.face)
		if (!fc.IsD() && (fc.V(0)->IsD() || fc.V(1)->IsD() || fc.V(2)->IsD())) {
			fc.SetD();
			markedFaces.push_back(&fc);
		}
	const int vn = m.cm.vn, fn = m.cm.fn;
	m.cm.vn -= int(marked.size());
	m.cm.fn -= int(markedFaces.size());
	MeshModel* nm = nullptr;
	try {
		nm = md.addNewMesh(m.cm, label, true);
	}
	catch (...) {
		for (auto v : marked) v->ClearD();
		for (auto fc : markedFaces) fc->ClearD();
		m.cm.vn = vn;
		m.cm.fn = fn;
		throw;
	}
	for (auto v : marked) v->ClearD();
	for (auto fc : markedFaces) fc->ClearD();
	m.cm.vn = vn;
	m.cm.fn = fn;
	if (size_t(nm->cm.vert.size()) != n)
		throw MLException("plantscan: the cleaned layer has an unexpected number of vertices");
	for (size_t i = 0; i < n; ++i)
		setPointFromResult(nm->cm.vert[size_t(rank[r.source[i]])], r, i);
#else
	MeshModel* nm = md.addNewMesh("", label, true);
	nm->cm.Tr = m.cm.Tr;
	if (m.hasDataMask(MeshModel::MM_VERTCOLOR))
		nm->updateDataMask(MeshModel::MM_VERTCOLOR);
	if (n > 0) {
		auto vi = vcg::tri::Allocator<CMeshO>::AddVertices(nm->cm, n);
		for (size_t i = 0; i < n; ++i, ++vi) {
			const CMeshO::VertexType& src = *f.verts[r.source[i]];
			vi->N() = src.N();
			vi->C() = src.C();
			setPointFromResult(*vi, r, i);
		}
	}
#endif
	return nm;
}

// The up axis a segmentation used, kept with the layer's labels (a
// per-mesh attribute) so the leaf-mesh filter orients normals as
// `plantscan measure` does; removed when there was none.
const char* UP_ATTRIBUTE = "plantscan_up";

void storeUp(CMeshO& cm, double x, double y, double z)
{
	using A = vcg::tri::Allocator<CMeshO>;
	auto h = A::FindPerMeshAttribute<vcg::Point3d>(cm, UP_ATTRIBUTE);
	if (!A::IsValidHandle(cm, h)) {
		A::DeletePerMeshAttribute(cm, UP_ATTRIBUTE);
		if (!(std::isfinite(x) && std::isfinite(y) && std::isfinite(z)))
			return;
		h = A::AddPerMeshAttribute<vcg::Point3d>(cm, UP_ATTRIBUTE);
	}
	if (std::isfinite(x) && std::isfinite(y) && std::isfinite(z))
		h() = vcg::Point3d(x, y, z);
	else
		A::DeletePerMeshAttribute(cm, UP_ATTRIBUTE);
}

// The stored up axis, (0, 0, 0) when there is none.
vcg::Point3d storedUp(CMeshO& cm)
{
	using A = vcg::tri::Allocator<CMeshO>;
	auto h = A::FindPerMeshAttribute<vcg::Point3d>(cm, UP_ATTRIBUTE);
	return A::IsValidHandle(cm, h) ? vcg::Point3d(h()) : vcg::Point3d(0, 0, 0);
}

// Per-vertex Scalarm attribute `name` of the live vertices as ints (empty
// when the layer has none).
std::vector<int32_t> intAttribute(CMeshO& cm, const FlatLayer& f, const char* name)
{
	auto h = vcg::tri::Allocator<CMeshO>::FindPerVertexAttribute<Scalarm>(cm, name);
	std::vector<int32_t> out;
	if (!vcg::tri::Allocator<CMeshO>::IsValidHandle(cm, h))
		return out;
	out.reserve(f.verts.size());
	for (auto v : f.verts) {
		const Scalarm x = h[vertexIndex(cm, v)];
		if (!std::isfinite(double(x)) || std::fabs(double(x)) > 2e9)
			throw MLException(
				QString("plantscan: the per-vertex attribute \"") + name +
				"\" holds a value that is not a label (" + QString::number(double(x)) + ")");
		out.push_back(int32_t(std::lround(double(x))));
	}
	return out;
}

// A new layer holding a triangle mesh (positions 3 per vertex, faces 3
// indices each). 2025 API: built as a mesh of the plugin's own and copied
// into the document by the host's code (see addCleanedLayer); 2020 API:
// filled in place.
MeshModel* addMeshLayer(
	MeshDocument& md,
	const QString& label,
	const rust::Vec<double>& pos,
	const rust::Vec<uint32_t>& faces)
{
	const size_t nv = pos.size() / 3, nf = faces.size() / 3;
#if PLANTSCAN_ML_API >= 2022
	CMeshO lm;
	CMeshO& cm = lm;
#else
	MeshModel* nm = md.addNewMesh("", label, true);
	CMeshO& cm = nm->cm;
#endif
	if (nv > 0) {
		vcg::tri::Allocator<CMeshO>::AddVertices(cm, nv);
		for (size_t i = 0; i < nv; ++i)
			cm.vert[i].P() =
				Point3m(Scalarm(pos[3 * i]), Scalarm(pos[3 * i + 1]), Scalarm(pos[3 * i + 2]));
	}
	if (nf > 0) {
		vcg::tri::Allocator<CMeshO>::AddFaces(cm, nf);
		for (size_t k = 0; k < nf; ++k)
			for (int j = 0; j < 3; ++j) {
				const uint32_t vi = faces[3 * k + size_t(j)];
				if (size_t(vi) >= nv)
					throw MLException("plantscan: a leaf mesh face refers to a missing vertex");
				cm.face[k].V(j) = &cm.vert[vi];
			}
	}
#if PLANTSCAN_ML_API >= 2022
	MeshModel* nm = md.addNewMesh(lm, label, true);
#endif
	psml::updateBoxAndNormals(*nm);
	if (size_t(nm->cm.vn) != nv || size_t(nm->cm.fn) != nf)
		throw MLException("plantscan: the leaf mesh layer has an unexpected size");
	return nm;
}

const QStringList METHODS = {"auto", "euclidean", "dbscan", "kmeans"};

void addUp(RichParameterList& par)
{
	const char* axes[3] = {"up_x", "up_y", "up_z"};
	const char* names[3] = {"Up X", "Up Y", "Up Z"};
	for (int k = 0; k < 3; ++k)
		par.addParam(RichFloat(
			axes[k],
			0,
			names[k],
			"Known up direction of the plant (x, y, z; any length). Leave all three 0 to "
			"take it from the ground plane, else to estimate it from the plant's shape."));
}

void addSegmentParams(RichParameterList& par)
{
	par.addParam(RichEnum(
		"method",
		0,
		METHODS,
		"Method",
		"auto: stem and leaves where leaves branch off (default, no parameters); euclidean: "
		"the seed thesis's region growing with radius r_th; dbscan: DBSCAN baseline (eps, "
		"min_pts); kmeans: k-means baseline, k by silhouette."));
	par.addParam(RichFloat(
		"radius",
		0,
		"Radius",
		"euclidean: adjacency radius r_th; dbscan: eps. Model units; 0 = chosen from the "
		"cloud (the value used is returned as `radius` and logged). Must stay 0 for auto "
		"and kmeans."));
	par.addParam(RichInt(
		"min_points",
		0,
		"Min points",
		"euclidean: smallest cluster kept; dbscan: min_pts. 0 = the default (10). Must stay "
		"0 for auto and kmeans."));
	par.addParam(RichBool(
		"clean",
		true,
		"Clean first",
		"Remove ground, pot and outliers before segmenting (as `plantscan segment`); "
		"removed points get organ 0. Off: segment the cloud as it is."));
	addUp(par);
}

plantscan_ml::SegmentParams segmentParams(const RichParameterList& par)
{
	plantscan_ml::SegmentParams p;
	p.method = uint8_t(par.getEnum("method"));
	p.radius = double(par.getFloat("radius"));
	const int mp = par.getInt("min_points");
	if (mp < 0)
		throw MLException("plantscan: min_points must be >= 0 (0 = default)");
	p.min_points = uint32_t(mp);
	p.clean = par.getBool("clean");
	p.up_x = double(par.getFloat("up_x"));
	p.up_y = double(par.getFloat("up_y"));
	p.up_z = double(par.getFloat("up_z"));
	return p;
}

#if PLANTSCAN_ML_API >= 2022
template <class V>
QVariant vector(const V& v)
{
	Eigen::VectorXd e(Eigen::Index(v.size()));
	for (size_t i = 0; i < v.size(); ++i)
		e[Eigen::Index(i)] = double(v[i]);
	return QVariant::fromValue(e);
}
#endif

}  // namespace

FilterPlantscanPlugin::FilterPlantscanPlugin()
{
	typeList = {FP_PLANT_CLEAN, FP_PLANT_SEGMENT, FP_PLANT_TRAITS, FP_PLANT_LEAF_MESHES};
	for (psml::Id t : types())
		actionList.push_back(new QAction(filterName(t), this));
}

QString FilterPlantscanPlugin::pluginName() const
{
	return "FilterPlantscan";
}

QString FilterPlantscanPlugin::filterName(psml::Id f) const
{
	switch (f) {
	case FP_PLANT_CLEAN: return "Plant: clean point cloud";
	case FP_PLANT_SEGMENT: return "Plant: segment stem and leaves";
	case FP_PLANT_TRAITS: return "Plant: measure traits";
	case FP_PLANT_LEAF_MESHES: return "Plant: leaf meshes (screened Poisson)";
	default: return QString();
	}
}

QString FilterPlantscanPlugin::pythonFilterName(psml::Id f) const
{
	switch (f) {
	case FP_PLANT_CLEAN: return "compute_plant_cleaning";
	case FP_PLANT_SEGMENT: return "compute_plant_segmentation";
	case FP_PLANT_TRAITS: return "compute_plant_traits";
	case FP_PLANT_LEAF_MESHES: return "generate_plant_leaf_meshes";
	default: return QString();
	}
}

QString FilterPlantscanPlugin::filterInfo(psml::Id f) const
{
	switch (f) {
	case FP_PLANT_CLEAN:
		return "plantscan: removes ground/pot (RANSAC plane), soil-coloured points near it, "
			   "statistical and radius outliers and everything not connected to the plant, with "
			   "optional voxel down-sampling. The plant is added as a new layer; the input layer "
			   "is left unchanged. Each step's removals are logged.";
	case FP_PLANT_SEGMENT:
		return "plantscan: labels every vertex stem, leaf or unlabelled (ground, outliers, "
			   "non-finite). Writes per-vertex custom attributes <i>organ</i> (0 unlabelled, 1 "
			   "stem, 2 leaf) and <i>leaf</i> (leaf id 1..n, 0 off leaves), sets vertex quality to "
			   "the leaf id and colours vertices by leaf (stem brown, unlabelled grey). Returns "
			   "radius (euclidean/dbscan; NaN otherwise), leaf_count, stem_points, leaf_points, "
			   "unlabelled_points.";
	case FP_PLANT_TRAITS:
		return "plantscan: segments the plant (same parameters as <i>Plant: segment stem and "
			   "leaves</i>) and measures it as <tt>plantscan measure</tt> does: stem height, "
			   "stem diameter, plant height, leaf count and per-leaf length, width and area (trimmed screened "
			   "Poisson meshes, unless <i>area</i> is off). Logs the trait table and the areas; "
			   "returns leaf_count, stem_height, stem_diameter, plant_height, plant_leaf_area (NaN = not "
			   "measured) and the vectors leaf_ids, leaf_length, leaf_width, leaf_area. Lengths "
			   "in cm (areas in cm²) when scale (cm per model unit) is given, else in model "
			   "units. The layer is not changed.";
	case FP_PLANT_LEAF_MESHES:
		return "plantscan: a trimmed screened Poisson surface for every leaf, as <tt>plantscan "
			   "measure --meshes</tt> writes them to leaves.ply. Uses the layer's per-vertex "
			   "<i>leaf</i> (and <i>organ</i>) attributes, e.g. from <i>Plant: segment stem and "
			   "leaves</i>; a layer without them is segmented first (same parameters). Adds one "
			   "layer per leaf (\"leaf N\", coloured like the leaf) or one layer \"leaves\" with "
			   "per-face attribute <i>leaf</i>, face quality = leaf id and faces coloured by "
			   "leaf. Logs each leaf's area; returns leaf_ids, leaf_area (vectors, NaN = no "
			   "area), total_leaf_area, layers, faces. Areas in cm² when scale is given, else "
			   "in model units². The input layer is not changed.";
	default: return QString();
	}
}

int FilterPlantscanPlugin::getPreConditions(psml::Action*) const
{
	return MeshModel::MM_NONE;
}

int FilterPlantscanPlugin::postCondition(psml::Action* a) const
{
	switch (ID(a)) {
	case FP_PLANT_SEGMENT: return MeshModel::MM_VERTCOLOR | MeshModel::MM_VERTQUALITY;
	default: return MeshModel::MM_NONE;  // clean adds a layer; traits only measures
	}
}

psml::Arity FilterPlantscanPlugin::filterArity(psml::Action*) const
{
	return psml::Base::SINGLE_MESH;
}

void FilterPlantscanPlugin::say(const std::string& s)
{
	psml::log(*this, s);
}

void FilterPlantscanPlugin::addParameters(psml::Id id, const MeshModel&, RichParameterList& par)
	const
{
	switch (id) {
	case FP_PLANT_CLEAN:
		par.addParam(RichFloat(
			"voxel_size",
			0,
			"Voxel size",
			"Down-sample first to one point per voxel of this edge length (model units). 0 = "
			"keep every point."));
		par.addParam(RichBool(
			"ground",
			true,
			"Remove ground",
			"Find the ground or pot plane (RANSAC) and remove it; its normal also gives the up "
			"axis."));
		par.addParam(RichEnum(
			"vegetation",
			0,
			QStringList{"auto", "always", "never"},
			"Vegetation mask",
			"Colour mask (ExG - ExR, Otsu threshold) removing soil-coloured points: auto = only "
			"near a found ground plane; always; never. Needs vertex colours."));
		par.addParam(RichInt(
			"sor_k",
			16,
			"SOR neighbours",
			"Statistical outlier removal: neighbours whose mean distance is compared. 0 = off."));
		par.addParam(RichFloat(
			"sor_std",
			2.0,
			"SOR std ratio",
			"Statistical outlier removal: points farther than mean + this many standard "
			"deviations are removed."));
		par.addParam(RichFloat(
			"ror_radius",
			0,
			"ROR radius",
			"Radius outlier removal: search radius in model units. 0 = off."));
		par.addParam(RichInt(
			"ror_min",
			4,
			"ROR min neighbours",
			"Radius outlier removal: fewest other points within the radius for a point to stay."));
		par.addParam(RichBool(
			"all_components",
			false,
			"Keep all components",
			"Keep every connected component instead of only the plant's."));
		addUp(par);
		break;
	case FP_PLANT_SEGMENT: addSegmentParams(par); break;
	case FP_PLANT_TRAITS:
		addSegmentParams(par);
		par.addParam(RichFloat(
			"scale",
			0,
			"Scale (cm per unit)",
			"Centimetres per model unit (e.g. 0.1 for a cloud in mm, 100 for metres); lengths "
			"and areas are then in cm / cm². 0 = report in model units."));
		par.addParam(RichBool(
			"area",
			true,
			"Leaf area",
			"Measure each leaf's area from its trimmed screened Poisson mesh (as plantscan "
			"measure; the slowest step). Off: areas are NaN (plantscan measure --no-area)."));
		break;
	case FP_PLANT_LEAF_MESHES:
		par.addParam(RichBool(
			"use_labels",
			true,
			"Use the layer's labels",
			"Mesh the leaves given by the layer's per-vertex leaf (and organ) attributes when it "
			"has them. Off, or when it has none: segment the layer first with the parameters "
			"below."));
		addSegmentParams(par);
		par.addParam(RichInt(
			"depth",
			0,
			"Octree depth",
			"Screened Poisson octree depth (2..10): finer surfaces with more faces at higher "
			"depths. 0 = chosen per leaf from its extent and point spacing (finest cell about "
			"one spacing, depth 4..8)."));
		par.addParam(RichFloat(
			"trim",
			0.5,
			"Trim density",
			"Cut the closed Poisson surface away where the sampling density is below this "
			"fraction of the median density at the points (0 < t < 10). Higher trims more; 0.5 "
			"ends the surface where the points end."));
		par.addParam(RichBool(
			"fill_holes",
			true,
			"Fill holes",
			"After trimming, close interior holes smaller than half of a piece's outline."));
		par.addParam(RichBool(
			"separate_layers",
			true,
			"One layer per leaf",
			"On: a new layer \"leaf N\" per leaf. Off: one layer \"leaves\" with the per-face "
			"attribute leaf (and face quality) holding the leaf id."));
		par.addParam(RichFloat(
			"scale",
			0,
			"Scale (cm per unit)",
			"Centimetres per model unit for the reported areas (cm²). 0 = model units². The "
			"meshes stay in model units."));
		break;
	default: break;
	}
}

psml::Outputs FilterPlantscanPlugin::run(
	psml::Id id,
	const RichParameterList& par,
	MeshDocument& md,
	unsigned int& postConditionMask,
	vcg::CallBackPos* cb)
{
	MeshModel* mp = md.mm();
	if (mp == nullptr)
		throw MLException("plantscan: no current layer; load a plant point cloud first");
	MeshModel& m = *mp;
	psml::Outputs out;
	try {
		progress(cb, 0, "plantscan: copying the layer");
		FlatLayer f = flatten(m);
		const auto pos = slice(f.positions);
		const auto col = slice(f.colors);
		const auto nrm = slice(f.normals);
		switch (id) {
		case FP_PLANT_CLEAN: {
			plantscan_ml::CleanParams p;
			p.up_x = double(par.getFloat("up_x"));
			p.up_y = double(par.getFloat("up_y"));
			p.up_z = double(par.getFloat("up_z"));
			p.voxel_size = double(par.getFloat("voxel_size"));
			p.ground = par.getBool("ground");
			p.vegetation = uint8_t(par.getEnum("vegetation"));
			const int k = par.getInt("sor_k"), rmin = par.getInt("ror_min");
			if (k < 0 || rmin < 0)
				throw MLException("plantscan: sor_k and ror_min must be >= 0");
			p.sor_k = uint32_t(k);
			p.sor_std = double(par.getFloat("sor_std"));
			p.ror_radius = double(par.getFloat("ror_radius"));
			p.ror_min = uint32_t(rmin);
			p.all_components = par.getBool("all_components");
			progress(cb, 10, "plantscan: cleaning");
			const plantscan_ml::CleanResult r = plantscan_ml::clean_cloud(pos, col, nrm, p);
			progress(cb, 90, "plantscan: adding the cleaned layer");
			const size_t n = r.source.size();
			MeshModel* nm = addCleanedLayer(md, m, f, r);
			psml::updateBoxAndNormals(*nm);
			say(std::string(r.log));
			say("plantscan clean: kept " + std::to_string(n) + " of " +
				std::to_string(r.input_points) + " points" +
				(r.ground_found ? ", ground found" : ", no ground plane"));
			out["kept_points"] = QVariant(int(n));
			out["removed_points"] = QVariant(int(r.input_points - n));
			out["ground_found"] = QVariant(r.ground_found);
			postConditionMask = MeshModel::MM_NONE;
			break;
		}
		case FP_PLANT_SEGMENT: {
			progress(cb, 10, "plantscan: segmenting stem and leaves");
			const plantscan_ml::SegmentResult r =
				plantscan_ml::segment_cloud(pos, col, nrm, segmentParams(par));
			progress(cb, 90, "plantscan: writing organ and leaf labels");
			m.updateDataMask(MeshModel::MM_VERTCOLOR | MeshModel::MM_VERTQUALITY);
			auto organ = scalarAttribute(m.cm, "organ");
			auto leaf = scalarAttribute(m.cm, "leaf");
			for (size_t i = 0; i < f.verts.size(); ++i) {
				CMeshO::VertexPointer v = f.verts[i];
				const size_t vi = vertexIndex(m.cm, v);
				organ[vi] = Scalarm(r.organ[i]);
				leaf[vi] = Scalarm(r.leaf[i]);
				v->Q() = Scalarm(r.leaf[i]);
				v->C() = vcg::Color4b(r.colors[3 * i], r.colors[3 * i + 1], r.colors[3 * i + 2], 255);
			}
			storeUp(m.cm, r.up_x, r.up_y, r.up_z);
			say(std::string(r.log));
			say("plantscan segmentation (" + std::string(r.method) + "): " +
				std::to_string(r.leaf_count) + " leaves, " + std::to_string(r.stem_points) +
				" stem points, " + std::to_string(r.leaf_points) + " leaf points, " +
				std::to_string(r.unlabelled_points) + " unlabelled");
			out["radius"] = QVariant(double(r.radius));
			out["leaf_count"] = QVariant(int(r.leaf_count));
			out["stem_points"] = QVariant(int(r.stem_points));
			out["leaf_points"] = QVariant(int(r.leaf_points));
			out["unlabelled_points"] = QVariant(int(r.unlabelled_points));
			postConditionMask = MeshModel::MM_VERTCOLOR | MeshModel::MM_VERTQUALITY;
			break;
		}
		case FP_PLANT_TRAITS: {
			const double scale = double(par.getFloat("scale"));
			const bool area = par.getBool("area");
			progress(
				cb, 10,
				area ? "plantscan: segmenting, measuring, meshing leaves"
					 : "plantscan: segmenting and measuring");
			const plantscan_ml::TraitsResult r =
				plantscan_ml::measure_traits(pos, col, nrm, segmentParams(par), scale, area);
			progress(cb, 95, "plantscan: reporting");
			say(std::string(r.table));
			out["leaf_count"] = QVariant(int(r.leaf_count));
			out["stem_height"] = QVariant(double(r.stem_height));
			out["stem_diameter"] = QVariant(double(r.stem_diameter));
			out["plant_height"] = QVariant(double(r.plant_height));
			out["plant_leaf_area"] = QVariant(double(r.plant_leaf_area));
#if PLANTSCAN_ML_API >= 2022
			out["leaf_ids"] = vector(r.leaf_id);
			out["leaf_length"] = vector(r.leaf_length);
			out["leaf_width"] = vector(r.leaf_width);
			out["leaf_area"] = vector(r.leaf_area);
#endif
			postConditionMask = MeshModel::MM_NONE;
			break;
		}
		case FP_PLANT_LEAF_MESHES: {
			std::vector<int32_t> organ, leaf;
			if (par.getBool("use_labels")) {
				leaf = intAttribute(m.cm, f, "leaf");
				if (!leaf.empty())
					organ = intAttribute(m.cm, f, "organ");
			}
			plantscan_ml::MeshParams mp;
			const int depth = par.getInt("depth");
			if (depth < 0)
				throw MLException("plantscan: depth must be >= 0 (0 = automatic)");
			mp.depth = uint32_t(depth);
			mp.trim = double(par.getFloat("trim"));
			mp.fill_holes = par.getBool("fill_holes");
			mp.scale = double(par.getFloat("scale"));
			mp.separate = par.getBool("separate_layers");
			const vcg::Point3d up = storedUp(m.cm);
			mp.label_up_x = up[0];
			mp.label_up_y = up[1];
			mp.label_up_z = up[2];
			progress(
				cb, 10,
				leaf.empty() ? "plantscan: segmenting, then meshing every leaf"
							 : "plantscan: meshing every leaf (screened Poisson)");
			const plantscan_ml::LeafMeshesResult r = plantscan_ml::leaf_meshes(
				pos, col, nrm, slice(organ), slice(leaf), segmentParams(par), mp);
			progress(cb, 80, "plantscan: adding the leaf mesh layers");
			int layers = 0;
			size_t faces = 0;
			if (mp.separate) {
				for (size_t k = 0; k < r.parts.size(); ++k) {
					const plantscan_ml::LeafPart& part = r.parts[k];
					MeshModel* nm = addMeshLayer(
						md, "leaf " + QString::number(part.id), part.positions, part.faces);
					nm->updateDataMask(MeshModel::MM_VERTCOLOR);
					const vcg::Color4b c(part.color[0], part.color[1], part.color[2], 255);
					for (auto& v : nm->cm.vert)
						v.C() = c;
					++layers;
					faces += part.faces.size() / 3;
					progress(
						cb, 80 + int(19 * (k + 1) / r.parts.size()),
						"plantscan: adding the leaf mesh layers");
				}
			}
			else {
				MeshModel* nm = addMeshLayer(md, "leaves", r.positions, r.faces);
				nm->updateDataMask(MeshModel::MM_FACECOLOR | MeshModel::MM_FACEQUALITY);
				auto fl = vcg::tri::Allocator<CMeshO>::AddPerFaceAttribute<Scalarm>(nm->cm, "leaf");
				size_t k = 0;
				for (auto& fc : nm->cm.face) {
					fl[k] = Scalarm(r.face_leaf[k]);
					fc.Q() = Scalarm(r.face_leaf[k]);
					fc.C() = vcg::Color4b(
						r.face_colors[3 * k], r.face_colors[3 * k + 1], r.face_colors[3 * k + 2], 255);
					++k;
				}
				layers = 1;
				faces = r.faces.size() / 3;
			}
			say(std::string(r.log));
			out["layers"] = QVariant(layers);
			out["faces"] = QVariant(int(faces));
			out["total_leaf_area"] = QVariant(double(r.total_area));
			out["segmented"] = QVariant(bool(r.segmented));
#if PLANTSCAN_ML_API >= 2022
			out["leaf_ids"] = vector(r.leaf_id);
			out["leaf_area"] = vector(r.leaf_area);
#endif
			postConditionMask = MeshModel::MM_NONE;
			break;
		}
		default: throw MLException("plantscan: unknown filter");
		}
	}
	catch (const rust::Error& e) {
		throw MLException(QString::fromUtf8(e.what()));
	}
	catch (const std::bad_alloc&) {
		throw MLException("plantscan: out of memory for layer \"" + m.label() + "\"");
	}
	progress(cb, 100, "plantscan: done");
	return out;
}

#if PLANTSCAN_ML_API >= 2022

FilterPlugin::FilterClass FilterPlantscanPlugin::getClass(const QAction* a) const
{
	switch (ID(a)) {
	case FP_PLANT_CLEAN: return FilterClass(FilterPlugin::Cleaning | FilterPlugin::PointSet);
	case FP_PLANT_SEGMENT:
		return FilterClass(FilterPlugin::PointSet | FilterPlugin::VertexColoring | FilterPlugin::Quality);
	case FP_PLANT_LEAF_MESHES: return FilterClass(FilterPlugin::Remeshing | FilterPlugin::PointSet);
	default: return FilterClass(FilterPlugin::Measure | FilterPlugin::PointSet);
	}
}

RichParameterList FilterPlantscanPlugin::initParameterList(const QAction* a, const MeshModel& m)
{
	RichParameterList par;
	addParameters(ID(a), m, par);
	return par;
}

std::map<std::string, QVariant> FilterPlantscanPlugin::applyFilter(
	const QAction* a,
	const RichParameterList& par,
	MeshDocument& md,
	unsigned int& postConditionMask,
	vcg::CallBackPos* cb)
{
	return run(ID(a), par, md, postConditionMask, cb);
}

#else

MeshFilterInterface::FilterClass FilterPlantscanPlugin::getClass(QAction* a)
{
	switch (ID(a)) {
	case FP_PLANT_CLEAN: return FilterClass(MeshFilterInterface::Cleaning | MeshFilterInterface::PointSet);
	case FP_PLANT_SEGMENT:
		return FilterClass(
			MeshFilterInterface::PointSet | MeshFilterInterface::VertexColoring |
			MeshFilterInterface::Quality);
	case FP_PLANT_LEAF_MESHES:
		return FilterClass(MeshFilterInterface::Remeshing | MeshFilterInterface::PointSet);
	default: return FilterClass(MeshFilterInterface::Measure | MeshFilterInterface::PointSet);
	}
}

void FilterPlantscanPlugin::initParameterSet(QAction* a, MeshModel& m, RichParameterList& par)
{
	addParameters(ID(a), m, par);
}

bool FilterPlantscanPlugin::applyFilter(
	QAction* a,
	MeshDocument& md,
	const RichParameterList& par,
	vcg::CallBackPos* cb)
{
	try {
		unsigned int mask = 0;
		const psml::Outputs out = run(ID(a), par, md, mask, cb);
		for (const auto& kv : out)
			say(kv.first + " = " + kv.second.toString().toStdString());
		return true;
	}
	catch (const std::exception& e) {
		errorMessage = QString::fromUtf8(e.what());
		return false;
	}
}

#endif

MESHLAB_PLUGIN_NAME_EXPORTER(FilterPlantscanPlugin)
