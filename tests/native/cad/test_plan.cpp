// SPDX-License-Identifier: GPL-3.0-or-later
// The DXF planting plan: what the file holds (one INSERT with its ATTRIBs per plant, a block
// per species, an owner for every object), and plans that cannot be drawn.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "verdant/cad/plan.hpp"
#include "verdant/common/errors.hpp"

namespace verdant::cad {
namespace {

Plan small_plan() {
  Plan p;
  p.species.push_back(
      {"CICA", "Cinnamomum camphora", "camphor tree", "tree", "cal-5cm", 20, 20, 0, 3, ""});
  p.species.push_back(
      {"PITO", "Pittosporum tobira", "Japanese pittosporum", "shrub", "c-10L", 3.5, 3, 0, 2, ""});
  p.plants = {{0, 500010, 3500010, 0},
              {0, 500040, 3500010, 30},
              {0, 500025, 3500040, 90},
              {1, 500010, 3500030, 0},
              {1, 500014, 3500030, 0}};
  p.beds.push_back(
      {{{500000, 3500000}, {500050, 3500000}, {500050, 3500050}, {500000, 3500050}}, "bed"});
  p.existing.push_back({500060, 3500060, 8, 4.2});
  p.sheet.date = "2026-12-13";
  return p;
}

std::string read(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::size_t count(const std::string& text, const std::string& entity) {
  std::size_t n = 0;
  for (std::size_t at = text.find("\n" + entity + "\n"); at != std::string::npos;
       at = text.find("\n" + entity + "\n", at + 1)) {
    ++n;
  }
  return n;
}

TEST(PlanDxf, OneInsertWithAttributesPerPlantAndABlockPerSpecies) {
  const auto path = std::filesystem::temp_directory_path() / "verdant_plan_test.dxf";
  const PlanReport r = write_plan_dxf(small_plan(), path.string());
  EXPECT_EQ(r.inserts, 5u);
  EXPECT_EQ(r.blocks, 2u);
  const std::string text = read(path);
  EXPECT_EQ(count(text, "INSERT"), 5u + 2u);  // the plants, and each species in the legend
  EXPECT_EQ(count(text, "ATTRIB"), 5u * 4u);
  EXPECT_EQ(count(text, "SEQEND"), 5u);
  EXPECT_EQ(count(text, "ATTDEF"), 2u * 4u);
  EXPECT_NE(text.find("\nPLNT-CICA\n"), std::string::npos);
  EXPECT_NE(text.find("$INSUNITS"), std::string::npos);
  // Every object of the OBJECTS section names its owner right after its handle.
  const std::string objects = text.substr(text.rfind("\nOBJECTS\n"));
  std::istringstream lines(objects);
  std::string code, value, previous;
  int handles = 0, owned = 0;
  while (std::getline(lines, code) && std::getline(lines, value)) {
    const auto trim = [](std::string s) { return s.erase(0, s.find_first_not_of(' ')); };
    if (trim(previous) == "5") ++handles, owned += trim(code) == "330";
    previous = code;
  }
  EXPECT_GT(handles, 10);
  EXPECT_EQ(owned, handles);
  std::filesystem::remove(path);
}

TEST(PlanDxf, PlansThatCannotBeDrawnAreRefusedAndLeaveNoFile) {
  const auto dir = std::filesystem::temp_directory_path();
  Plan empty;
  EXPECT_THROW(write_plan_dxf(empty, (dir / "e.dxf").string()), std::invalid_argument);
  Plan no_size = small_plan();
  no_size.species[1].crown_diameter_m = 0;
  EXPECT_THROW(write_plan_dxf(no_size, (dir / "n.dxf").string()), std::invalid_argument);
  Plan bad_index = small_plan();
  bad_index.plants[0].species = 7;
  EXPECT_THROW(write_plan_dxf(bad_index, (dir / "b.dxf").string()), std::invalid_argument);
  EXPECT_THROW(write_plan_dxf(small_plan(), (dir / "no-such-folder" / "p.dxf").string()), IoError);
  EXPECT_FALSE(std::filesystem::exists(dir / "e.dxf"));
  EXPECT_FALSE(std::filesystem::exists(dir / ".n.dxf.partial"));
}

}  // namespace
}  // namespace verdant::cad
