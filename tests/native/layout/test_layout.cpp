// SPDX-License-Identifier: GPL-3.0-or-later
// The planting layout: canopy rules recounted independently, determinism, PSO never worse than
// the heuristic, the species shares kept, and sites where nothing can be planted.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <stdexcept>

#include "verdant/common/errors.hpp"
#include "verdant/layout/layout.hpp"

namespace verdant::layout {
namespace {

// A 120 m x 80 m lawn crossed by a 6 m road, with a 20 m x 15 m building: 0.5 m cells.
ZoneRaster park() {
  ZoneRaster z;
  z.cell_size_m = 0.5;
  z.width = 240;
  z.height = 160;
  z.cells.assign(static_cast<std::size_t>(z.width * z.height),
                 static_cast<std::uint8_t>(Zone::Lawn));
  for (int r = 0; r < z.height; ++r) {
    for (int c = 0; c < z.width; ++c) {
      const double x = (c + 0.5) * 0.5, y = (r + 0.5) * 0.5;
      auto& cell = z.cells[static_cast<std::size_t>(r * z.width + c)];
      if (std::abs(y - 40.0) < 3.0) cell = static_cast<std::uint8_t>(Zone::Road);
      if (x > 80 && x < 100 && y > 55 && y < 70) cell = static_cast<std::uint8_t>(Zone::Building);
    }
  }
  return z;
}

std::vector<SpeciesSpec> palette() {
  std::vector<SpeciesSpec> s;
  const double tree_crowns[] = {4.0, 3.5, 3.0, 2.5, 2.0, 1.8};
  for (int i = 0; i < 6; ++i) {
    s.push_back(
        {"tree" + std::to_string(i), Layer::Tree, tree_crowns[i], 0.6 + 0.05 * i, 1.0, {i % 2}});
  }
  const double shrub_crowns[] = {1.2, 1.0, 0.8, 0.6};
  for (int i = 0; i < 4; ++i) {
    s.push_back({"shrub" + std::to_string(i), Layer::Shrub, shrub_crowns[i], 0.7, 1.0, {i % 2}});
  }
  return s;
}

LayoutOptions options(std::uint64_t seed, bool optimise) {
  LayoutOptions o;
  o.seed = seed;
  o.communities = 2;
  o.optimise = optimise;
  o.max_iterations = 60;
  o.particles = 8;
  return o;
}

TEST(Layout, CanopyRulesHoldWhenRecountedIndependently) {
  const ZoneRaster z = park();
  const auto species = palette();
  const LayoutResult r = plan_layout(z, species, options(3, true));
  ASSERT_GT(r.plants.size(), 50u);
  ASSERT_GT(r.polygons.size(), 5u);
  EXPECT_EQ(r.violations.total(), 0);
  // Recount by brute force: every pair of crowns of the layers the rules constrain.
  int overlaps = 0;
  for (std::size_t i = 0; i < r.plants.size(); ++i) {
    for (std::size_t j = i + 1; j < r.plants.size(); ++j) {
      const auto& a = r.plants[i];
      const auto& b = r.plants[j];
      const double d = std::hypot(a.position.x - b.position.x, a.position.y - b.position.y);
      if (d < a.crown_radius_m + b.crown_radius_m - 1e-6) ++overlaps;
    }
  }
  EXPECT_EQ(overlaps, 0);
  // Every crown lies inside its own polygon, and every polygon on lawn cells only.
  EXPECT_EQ(check_layout(z, r.polygons, r.plants, species).total(), 0);
}

TEST(Layout, TheIndependentCheckFindsAPlantedOverlap) {
  const ZoneRaster z = park();
  const auto species = palette();
  LayoutResult r = plan_layout(z, species, options(3, false));
  std::size_t tree = 0;
  while (tree < r.plants.size() &&
         species[static_cast<std::size_t>(r.plants[tree].species)].layer != Layer::Tree)
    ++tree;
  ASSERT_LT(tree, r.plants.size());
  PlacedPlant copy = r.plants[tree];
  copy.position.x += 0.5;  // a second tree half a metre from the first
  r.plants.push_back(copy);
  EXPECT_GE(check_layout(z, r.polygons, r.plants, species).tree_overlap, 1);
}

TEST(Layout, SameSeedSameLayoutOtherSeedAnother) {
  const ZoneRaster z = park();
  const auto species = palette();
  const LayoutResult a = plan_layout(z, species, options(11, true));
  const LayoutResult b = plan_layout(z, species, options(11, true));
  const LayoutResult c = plan_layout(z, species, options(12, true));
  ASSERT_EQ(a.plants.size(), b.plants.size());
  for (std::size_t i = 0; i < a.plants.size(); ++i) {
    EXPECT_EQ(a.plants[i].species, b.plants[i].species);
    EXPECT_EQ(a.plants[i].position.x, b.plants[i].position.x);
    EXPECT_EQ(a.plants[i].position.y, b.plants[i].position.y);
  }
  EXPECT_EQ(a.history, b.history);
  bool differs = a.plants.size() != c.plants.size();
  for (std::size_t i = 0; !differs && i < a.plants.size(); ++i) {
    differs = a.plants[i].position.x != c.plants[i].position.x;
  }
  EXPECT_TRUE(differs);
}

TEST(Layout, PsoIsNeverWorseThanTheHeuristicAndReportsWhyItStopped) {
  const LayoutResult r = plan_layout(park(), palette(), options(5, true));
  EXPECT_LE(r.final.objective, r.heuristic.objective + 1e-12);
  ASSERT_FALSE(r.history.empty());
  for (std::size_t i = 1; i < r.history.size(); ++i) EXPECT_LE(r.history[i], r.history[i - 1]);
  EXPECT_FALSE(r.stop_reason.empty());
  if (!r.converged) {
    EXPECT_EQ(r.iterations, 60);
  }
}

// The greedy plant sequence uses up the best-scored species in the first rooms it visits, side
// by side; the swarm's species priorities spread them out. The mix must stay what it was and the
// plants' T_scores must stay Eq. 11's (the priorities only order the greedy choice).
TEST(Layout, PsoPrioritiesSpreadTheBestSpeciesAndKeepTheMix) {
  auto species = palette();
  for (std::size_t s = 0; s < species.size(); ++s) {
    species[s].score = s % 2 ? 0.95 : 0.45;
    species[s].communities = {0, 1};
  }
  LayoutOptions o = options(4, true);
  o.max_iterations = 80;
  o.priority_range = 0.0;
  const LayoutResult poses_only = plan_layout(park(), species, o);
  o.priority_range = 0.5;
  const LayoutResult both = plan_layout(park(), species, o);
  EXPECT_DOUBLE_EQ(both.heuristic.objective, poses_only.heuristic.objective);
  EXPECT_LT(both.final.objective, poses_only.final.objective);
  EXPECT_LT(both.final.objective, 0.99 * both.heuristic.objective);
  std::map<int, int> a, b;
  for (const auto& plant : poses_only.plants) ++a[plant.species];
  for (const auto& plant : both.plants) ++b[plant.species];
  EXPECT_EQ(a, b);
  double q = 0;
  for (const auto& plant : both.plants) q += plant.q;
  EXPECT_NEAR(q, both.final.seq, 1e-9 * both.final.seq);
  EXPECT_EQ(both.violations.total(), 0);
}

TEST(Layout, SpeciesSharesAreKeptAndNoSpeciesExceedsTheCap) {
  auto species = palette();
  species[0].share = 5.0;  // asks for far more of one tree than a 25 % cap allows
  LayoutOptions o = options(2, false);
  o.max_species_share = 0.25;  // six tree species can meet it (6 x 25 % > 100 %)
  const LayoutResult r = plan_layout(park(), species, o);
  std::map<int, int> trees;
  int total = 0, rooms_for_0 = 0;
  for (const auto& p : r.plants) {
    if (species[static_cast<std::size_t>(p.species)].layer == Layer::Tree) {
      ++trees[p.species];
      ++total;
      rooms_for_0 += p.slot_radius_m >= species[0].crown_radius_m;
    }
  }
  ASSERT_GT(total, 10);
  EXPECT_EQ(r.over_quota, 0);
  // The cap moves the excess to smaller-crowned species (they fit its rooms).
  const int cap = static_cast<int>(std::floor(0.25 * total));
  EXPECT_LE(trees[0], cap);
  // And no further: species 0 keeps its cap, or its share of the rooms broad enough for it,
  // which it shares with the trees of its size class (crowns down to 75 % of its own).
  double class_share = 0;
  for (const auto& sp : species) {
    if (sp.layer == Layer::Tree && sp.crown_radius_m >= 0.75 * species[0].crown_radius_m)
      class_share += sp.share;
  }
  const int its_rooms = static_cast<int>(std::floor(rooms_for_0 * species[0].share / class_share));
  EXPECT_GE(trees[0], std::min(cap, its_rooms) - 1);
  EXPECT_GE(rooms_for_0, 3);
}

TEST(Layout, SiteWithoutLawnOrRoomIsAnError) {
  ZoneRaster z = park();
  std::fill(z.cells.begin(), z.cells.end(), static_cast<std::uint8_t>(Zone::Paving));
  EXPECT_THROW(plan_layout(z, palette(), options(1, false)), verdant::Error);
  // A lawn strip one cell wide: no polygon fits.
  for (int c = 0; c < z.width; ++c) z.cells[static_cast<std::size_t>(10 * z.width + c)] = 0;
  EXPECT_THROW(plan_layout(z, palette(), options(1, false)), verdant::Error);
}

// Lawn strips 12 m wide between 3 m paths: beds drawn at 300 m2 (about 10 m across) cannot lie
// in them whole, so the heuristic shrinks them to the room there is instead of leaving the
// strips bare.
ZoneRaster strips(double lawn_m = 12.0) {
  ZoneRaster z = park();
  for (int r = 0; r < z.height; ++r) {
    for (int c = 0; c < z.width; ++c) {
      const double y = (r + 0.5) * 0.5;
      auto& cell = z.cells[static_cast<std::size_t>(r * z.width + c)];
      cell = static_cast<std::uint8_t>(std::fmod(y, lawn_m + 3.0) < 3.0 ? Zone::Path : Zone::Lawn);
    }
  }
  return z;
}

TEST(Layout, PolygonsTooBroadForTheLawnAreShrunkToFit) {
  LayoutOptions o = options(3, false);
  o.mean_polygon_area_m2 = 300.0;
  const LayoutResult r = plan_layout(strips(), palette(), o);
  EXPECT_GT(r.polygons_shrunk, r.polygons_requested / 2);
  double planted = 0;
  for (const auto& p : r.polygons) {
    planted += p.area_m2;
    EXPECT_GE(p.area_m2, 0.25 * 300.0 - 1e-6);  // never below the smallest bed drawn
  }
  // 80 % of the site is lawn (7,680 m2); the beds, asked for 55 % of it, get at least 35 %.
  EXPECT_GT(planted, 0.35 * 7680.0);
  EXPECT_EQ(check_layout(strips(), r.polygons, r.plants, palette()).total(), 0);
  // On an open lawn most beds keep the size they were drawn with.
  const LayoutResult open = plan_layout(park(), palette(), o);
  EXPECT_LT(open.polygons_shrunk, open.polygons_requested / 2);
}

TEST(Layout, TheSmallestCrownDoesNotFillEveryGapPastTheSpeciesCap) {
  // Twelve tree species, so a 10 % cap can be met; one has a crown far narrower than the rest
  // and a size class of its own, and fits the gaps that every broader crown leaves.
  std::vector<SpeciesSpec> species;
  for (int i = 0; i < 11; ++i) {
    species.push_back({"tree" + std::to_string(i), Layer::Tree, 4.0 - 0.15 * i, 0.7, 1.0, {0}});
  }
  species.push_back({"palm", Layer::Tree, 1.0, 0.7, 1.0, {0}});
  species.push_back({"shrub", Layer::Shrub, 0.8, 0.7, 1.0, {0}});
  const std::size_t palm = 11;
  LayoutOptions o = options(6, false);
  o.type_probability = {1.0, 0.0, 0.0, 0.0};
  const auto count_trees = [&](const LayoutResult& r) {
    std::map<int, int> trees;
    for (const auto& p : r.plants) {
      if (species[static_cast<std::size_t>(p.species)].layer == Layer::Tree) ++trees[p.species];
    }
    return trees;
  };
  const auto sum = [&](const std::map<int, int>& trees, bool with_palm) {
    int n = 0;
    for (const auto& [kind, count] : trees) n += with_palm || kind != static_cast<int>(palm) ? count : 0;
    return n;
  };
  o.max_species_share = 1.0;
  const auto uncapped = count_trees(plan_layout(park(), species, o));
  o.max_species_share = 0.10;
  const LayoutResult r = plan_layout(park(), species, o);
  const auto capped = count_trees(r);
  const int total = sum(capped, true);
  ASSERT_GT(uncapped.count(static_cast<int>(palm)) ? uncapped.at(static_cast<int>(palm)) : 0,
            static_cast<int>(0.10 * sum(uncapped, true)))
      << "without the cap the palm should take more than its tenth, or this case tests nothing";
  ASSERT_GT(total, 20);
  for (const auto& [kind, n] : capped) {
    EXPECT_LE(n, std::max(1, static_cast<int>(std::floor(0.10 * total + 1e-9))))
        << species[static_cast<std::size_t>(kind)].name << " of " << total << " trees";
  }
  // Only the palm's excess goes: every broader tree of the uncapped layout is kept.
  EXPECT_EQ(sum(capped, false), sum(uncapped, false));
  EXPECT_EQ(r.violations.total(), 0);
}

TEST(Layout, NarrowBedsDoNotGiveTheMixUpToTheNarrowCrowns) {
  // Strips 7 m wide: beds there hold the narrowest of the six tree species at most.
  LayoutOptions o = options(5, false);
  o.mean_polygon_area_m2 = 120.0;
  const auto species = palette();
  const LayoutResult r = plan_layout(strips(7.0), species, o);
  EXPECT_EQ(check_layout(strips(7.0), r.polygons, r.plants, species).total(), 0);
  // They still take no more than their share of the trees (the mix, and with it the 10-20-30
  // rule, is not given up to the room); a tree bed with no tree for the mix holds shrubs.
  std::map<int, int> trees;
  int total = 0, shrubs = 0;
  for (const auto& p : r.plants) {
    if (species[static_cast<std::size_t>(p.species)].layer == Layer::Tree) {
      ++trees[p.species];
      ++total;
    } else {
      ++shrubs;
    }
  }
  ASSERT_GT(total, 0);
  for (const auto& [kind, count] : trees) {
    EXPECT_LE(count, total / 6 + 1) << "tree species " << kind << " of " << total << " trees";
  }
  EXPECT_GT(shrubs, 10 * total);
  for (const auto& poly : r.polygons) {
    bool has_tree = false;
    for (const auto& p : r.plants) {
      has_tree |=
          p.polygon == poly.id && species[static_cast<std::size_t>(p.species)].layer == Layer::Tree;
    }
    if (poly.type == PolygonType::Tree) {
      EXPECT_TRUE(has_tree) << "tree bed " << poly.id;
    }
  }
}

TEST(Layout, BadOptionsAndSpeciesAreRefused) {
  const ZoneRaster z = park();
  LayoutOptions o = options(1, false);
  o.tree_spacing = 0.9;  // crowns would overlap
  EXPECT_THROW(plan_layout(z, palette(), o), std::invalid_argument);
  auto species = palette();
  species[0].crown_radius_m = 0.0;
  EXPECT_THROW(plan_layout(z, species, options(1, false)), std::invalid_argument);
  species = palette();
  species[1].communities = {7};
  EXPECT_THROW(plan_layout(z, species, options(1, false)), std::invalid_argument);
  o = options(1, true);
  o.priority_range = -0.1;
  EXPECT_THROW(plan_layout(z, palette(), o), std::invalid_argument);
}

}  // namespace
}  // namespace verdant::layout
