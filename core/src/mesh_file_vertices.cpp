// The vertex list of a mesh file in the file's own order (issue 19: `--points vertices`
// indices are the user's vertex ids). assimp cannot give it: its OBJ and PLY importers
// emit one vertex per face corner, and joining identical vertices renumbers them. Only
// the vertex records are read here; faces and everything else still come from assimp.
#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

#include "graspmap/core/error.h"
#include "graspmap/core/mesh_file.h"

namespace graspmap {
namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

// Each vertex record takes at least `min_bytes` of the file, so a count above
// size / min_bytes is a corrupt header, refused before allocating.
void CheckCount(const std::filesystem::path& path, std::uintmax_t count, std::uintmax_t min_bytes,
                std::string_view what) {
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  Require(!ec && count <= size / std::max<std::uintmax_t>(1, min_bytes),
          "{}: header claims {} {} but the file has only {} bytes", path.string(), count, what, ec ? 0 : size);
}

std::vector<Eigen::Vector3d> ReadObj(const std::filesystem::path& path, std::istream& in) {
  std::vector<Eigen::Vector3d> out;
  std::string line;
  long number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.size() < 2 || line[0] != 'v' || (line[1] != ' ' && line[1] != '\t')) continue;
    std::istringstream s(line.substr(2));
    double x, y, z;
    Require(static_cast<bool>(s >> x >> y >> z), "{}:{}: vertex line \"{}\" needs x y z", path.string(), number,
            line.substr(0, 80));
    out.emplace_back(x, y, z);
  }
  return out;
}

// The next OFF token, comments (#) dropped.
bool NextOffToken(std::istream& in, std::string& tok) {
  while (in >> tok) {
    if (tok[0] != '#') return true;
    std::string rest;
    std::getline(in, rest);
  }
  return false;
}

struct OffHeader {
  std::string keyword;  // OFF, COFF, NOFF, ...
  std::uintmax_t vertices = 0, faces = 0;
};

OffHeader ReadOffHeader(const std::filesystem::path& path, std::istream& in) {
  OffHeader h;
  Require(NextOffToken(in, h.keyword) && h.keyword.size() >= 3 && h.keyword.substr(h.keyword.size() - 3) == "OFF",
          "{}: no OFF header", path.string());
  std::string nv_text, nf_text, ne_text;
  Require(NextOffToken(in, nv_text) && NextOffToken(in, nf_text) && NextOffToken(in, ne_text), "{}: OFF counts line missing",
          path.string());
  auto count = [&](const std::string& text, std::string_view what) -> std::uintmax_t {
    try {
      return std::stoull(text);
    } catch (const std::exception&) {
      Fail("{}: OFF {} count \"{}\" is not a number", path.string(), what, text.substr(0, 40));
    }
  };
  h.vertices = count(nv_text, "vertex");
  h.faces = count(nf_text, "face");
  return h;
}

std::vector<Eigen::Vector3d> ReadOff(const std::filesystem::path& path, std::istream& in) {
  const OffHeader h = ReadOffHeader(path, in);
  Require(h.keyword == "OFF", "{}: header {} (colour, normal or texture variants) is not read for vertex order; use OBJ, "
          "PLY or plain OFF", path.string(), h.keyword);
  const std::uintmax_t nv = h.vertices;
  std::string tok;
  auto next = [&](std::string& t) { return NextOffToken(in, t); };
  CheckCount(path, nv, 6, "vertices");  // "0 0 0\n" at least
  std::vector<Eigen::Vector3d> out;
  out.reserve(static_cast<std::size_t>(nv));
  for (std::uintmax_t k = 0; k < nv; ++k) {
    std::array<double, 3> c{};
    for (double& v : c) {
      Require(next(tok), "{}: OFF ends inside vertex {} of {}", path.string(), k, nv);
      try {
        v = std::stod(tok);
      } catch (const std::exception&) {
        Fail("{}: OFF vertex {} coordinate \"{}\" is not a number", path.string(), k, tok);
      }
    }
    out.emplace_back(c[0], c[1], c[2]);
  }
  return out;
}

// PLY: the header's elements; the vertex element's x, y, z in ASCII or binary.
struct PlyProperty {
  std::string name, type, count_type;  // count_type set for list properties
};
struct PlyElement {
  std::string name;
  std::uintmax_t count = 0;
  std::vector<PlyProperty> props;
};

int PlyTypeSize(const std::filesystem::path& path, const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  Fail("{}: PLY property type \"{}\" is not a PLY type", path.string(), t);
}

// One binary value of type t, byte-swapped when the file's order is not the machine's.
double PlyValue(const unsigned char* p, const std::string& t, int n, bool swap) {
  unsigned char b[8];
  for (int i = 0; i < n; ++i) b[i] = swap ? p[n - 1 - i] : p[i];
  if (t == "float" || t == "float32") return std::bit_cast<float>(std::array<unsigned char, 4>{b[0], b[1], b[2], b[3]});
  if (n == 8) return std::bit_cast<double>(std::array<unsigned char, 8>{b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]});
  const bool is_signed = t == "char" || t == "int8" || t == "short" || t == "int16" || t == "int" || t == "int32";
  if (n == 1) return is_signed ? static_cast<double>(static_cast<std::int8_t>(b[0])) : b[0];
  if (n == 2) {
    std::uint16_t u;
    std::memcpy(&u, b, 2);
    return is_signed ? static_cast<double>(static_cast<std::int16_t>(u)) : u;
  }
  std::uint32_t u;
  std::memcpy(&u, b, 4);
  return is_signed ? static_cast<double>(static_cast<std::int32_t>(u)) : u;
}

struct PlyHeader {
  std::string format;
  std::vector<PlyElement> elements;
};

// The header up to end_header (in is left at the first record).
PlyHeader ReadPlyHeader(const std::filesystem::path& path, std::istream& in) {
  std::string line;
  std::getline(in, line);
  Require(line.rfind("ply", 0) == 0, "{}: no PLY header (first line \"{}\")", path.string(), line.substr(0, 40));
  PlyHeader header;
  std::string& format = header.format;
  std::vector<PlyElement>& elements = header.elements;
  bool ended = false;
  while (!ended && std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream s(line);
    std::string key;
    s >> key;
    if (key == "format") {
      s >> format;
    } else if (key == "element") {
      PlyElement e;
      std::string count;
      s >> e.name >> count;
      try {
        e.count = std::stoull(count);
      } catch (const std::exception&) {
        Fail("{}: PLY element {} count \"{}\" is not a number", path.string(), e.name, count);
      }
      elements.push_back(e);
    } else if (key == "property") {
      Require(!elements.empty(), "{}: PLY property before any element", path.string());
      PlyProperty p;
      s >> p.type;
      if (p.type == "list") s >> p.count_type >> p.type;
      s >> p.name;
      PlyTypeSize(path, p.type);
      if (!p.count_type.empty()) PlyTypeSize(path, p.count_type);
      elements.back().props.push_back(p);
    } else if (key == "end_header") {
      ended = true;
    }
  }
  Require(ended, "{}: PLY header has no end_header", path.string());
  Require(format == "ascii" || format == "binary_little_endian" || format == "binary_big_endian",
          "{}: PLY format \"{}\"; need ascii, binary_little_endian or binary_big_endian", path.string(), format);
  return header;
}

std::vector<Eigen::Vector3d> ReadPly(const std::filesystem::path& path, std::istream& in) {
  const auto [format, elements] = ReadPlyHeader(path, in);
  std::string line;
  const bool ascii = format == "ascii";
  const bool little = format == "binary_little_endian";
  const bool swap = !ascii && (little != (std::endian::native == std::endian::little));
  std::vector<Eigen::Vector3d> out;
  for (const PlyElement& e : elements) {
    const bool is_vertex = e.name == "vertex";
    std::array<int, 3> axis{-1, -1, -1};
    for (std::size_t k = 0; k < e.props.size(); ++k)
      for (int a = 0; a < 3; ++a)
        if (e.props[k].count_type.empty() && e.props[k].name == std::string(1, static_cast<char>('x' + a)))
          axis[static_cast<std::size_t>(a)] = static_cast<int>(k);
    if (is_vertex) {
      Require(axis[0] >= 0 && axis[1] >= 0 && axis[2] >= 0, "{}: PLY vertex element has no x, y, z properties",
              path.string());
      CheckCount(path, e.count, ascii ? 6 : 3, "vertices");
      out.reserve(static_cast<std::size_t>(e.count));
    }
    std::array<double, 3> c{};
    for (std::uintmax_t r = 0; r < e.count; ++r) {
      if (ascii) {
        Require(static_cast<bool>(std::getline(in, line)), "{}: PLY ends inside element {} record {} of {}",
                path.string(), e.name, r, e.count);
        if (!is_vertex) continue;
        std::istringstream s(line);
        std::vector<double> values;
        double v;
        while (s >> v) values.push_back(v);
        for (int a = 0; a < 3; ++a) {
          const auto k = static_cast<std::size_t>(axis[static_cast<std::size_t>(a)]);
          Require(k < values.size(), "{}: PLY vertex {} has {} values; x, y, z need {}", path.string(), r,
                  values.size(), k + 1);
          c[static_cast<std::size_t>(a)] = values[k];
        }
      } else {
        for (std::size_t k = 0; k < e.props.size(); ++k) {
          const PlyProperty& p = e.props[k];
          unsigned char buf[8];
          std::uintmax_t items = 1;
          if (!p.count_type.empty()) {
            const int n = PlyTypeSize(path, p.count_type);
            Require(static_cast<bool>(in.read(reinterpret_cast<char*>(buf), n)), "{}: PLY ends inside element {} record {}",
                    path.string(), e.name, r);
            const double count = PlyValue(buf, p.count_type, n, swap);
            Require(count >= 0 && count <= 1e6, "{}: PLY list of {} items in element {} record {}", path.string(), count,
                    e.name, r);
            items = static_cast<std::uintmax_t>(count);
          }
          const int n = PlyTypeSize(path, p.type);
          for (std::uintmax_t i = 0; i < items; ++i) {
            Require(static_cast<bool>(in.read(reinterpret_cast<char*>(buf), n)), "{}: PLY ends inside element {} record {}",
                    path.string(), e.name, r);
            for (int a = 0; a < 3; ++a)
              if (is_vertex && axis[static_cast<std::size_t>(a)] == static_cast<int>(k))
                c[static_cast<std::size_t>(a)] = PlyValue(buf, p.type, n, swap);
          }
        }
      }
      if (is_vertex) out.emplace_back(c[0], c[1], c[2]);
    }
    if (is_vertex) return out;
  }
  Fail("{}: PLY file has no vertex element", path.string());
}

// The fewest bytes one record of e can take: per property a digit and a separator in
// ASCII, its size (a list's count) in binary.
std::uintmax_t MinRecordBytes(const std::filesystem::path& path, const PlyElement& e, bool ascii) {
  std::uintmax_t bytes = 0;
  for (const auto& p : e.props)
    bytes += ascii ? 2 : static_cast<std::uintmax_t>(PlyTypeSize(path, p.count_type.empty() ? p.type : p.count_type));
  return std::max<std::uintmax_t>(bytes, 1);
}

}  // namespace

void CheckMeshHeader(const std::filesystem::path& path) {
  const std::string ext = Lower(path.extension().string());
  if (ext != ".ply" && ext != ".off") return;
  std::ifstream in(path, std::ios::binary);
  Require(static_cast<bool>(in), "{}: cannot open mesh file", path.string());
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  Require(!ec, "{}: cannot read the file size: {}", path.string(), ec.message());
  if (ext == ".off") {
    const OffHeader h = ReadOffHeader(path, in);
    // "0 0 0\n" per vertex and "0\n" per face at least.
    Require(h.vertices <= size / 6 && h.faces <= (size - 6 * h.vertices) / 2,
            "{}: OFF header claims {} vertices and {} faces but the file has only {} bytes", path.string(), h.vertices,
            h.faces, size);
    return;
  }
  const PlyHeader h = ReadPlyHeader(path, in);
  const auto at = in.tellg();
  std::uintmax_t left = at < 0 ? 0 : size - std::min<std::uintmax_t>(size, static_cast<std::uintmax_t>(at));
  for (const PlyElement& e : h.elements) {
    const std::uintmax_t min_bytes = MinRecordBytes(path, e, h.format == "ascii");
    Require(e.count <= left / min_bytes,
            "{}: PLY header claims {} {} records of at least {} bytes each, but {} bytes follow the header",
            path.string(), e.count, e.name, min_bytes, left);
    left -= e.count * min_bytes;
  }
}

std::vector<Eigen::Vector3d> ReadFileVertices(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  Require(static_cast<bool>(in), "{}: cannot open mesh file", path.string());
  const std::string ext = Lower(path.extension().string());
  if (ext == ".obj") return ReadObj(path, in);
  if (ext == ".off") return ReadOff(path, in);
  if (ext == ".ply") return ReadPly(path, in);
  Fail("{}: vertex ids in file order are read from OBJ, OFF and PLY files only, not {} files", path.string(),
       ext.empty() ? "extension-less" : ext);
}

}  // namespace graspmap
