//! The Feeder tab of a recording: the radial network drawn as a one-line
//! diagram, every bus coloured by its voltage deviation at the time cursor
//! (true and estimated side by side), DER buses and meters marked, and the
//! meters polled in slot k highlighted, so that scrubbing the timeline shows
//! the schedule walking over the network.
//!
//! The drawing is 2-D points and line strips on a tree layout computed here
//! ([`tree_layout`]), not a force-directed graph: a feeder has a natural
//! drawing (the trunk as a straight line, laterals branching off it) and a
//! force layout of 141 buses moves and tangles. Like the rest of the
//! recorder, this file depends on no other gridpoll module; the caller maps
//! its feeder into [`FeederLayout`].
//!
//! | entity path | archetype | steps | content |
//! |---|---|---|---|
//! | `feeder/network` | LineStrips2D, static | – | the branches (grey) |
//! | `feeder/substation` | Points2D, static | – | the slack bus, labelled |
//! | `feeder/ders` | Boxes2D, static | – | a square around every DER bus, labelled `DER j @ bus` |
//! | `feeder/meters` | Points2D, static | – | a dark ring under every metered bus |
//! | `feeder/meters/names` | Points2D, static | – | the sensor names, just below their meters |
//! | `feeder/legend` | TextDocument (markdown), static | – | what the colours mean, the colour scale |
//! | `feeder/<s>/true` | Points2D | 0..K | every bus, coloured by its true deviation (first Monte Carlo run) |
//! | `feeder/<s>/estimate` | Points2D | 0..K | every bus, coloured by the Kalman estimate |
//! | `feeder/<s>/polled` | Points2D | 1..K | a bright ring on the meters reporting in slot k, labelled |

use super::feeder_band::VoltageBand;
use super::{invalid, RecordError, Recorder, TIMELINE};

/// A feeder as the recorder draws it. Buses are indexed `0..bus_names.len()`.
#[derive(Debug, Clone, Default)]
pub struct FeederLayout {
    /// Bus labels as users know them (the case file's bus numbers).
    pub bus_names: Vec<String>,
    /// Parent of every bus towards the substation; `None` for the substation
    /// itself (exactly one bus).
    pub parent: Vec<Option<usize>>,
    /// The state index holding each bus's voltage deviation (`None` for the
    /// substation, whose voltage is fixed).
    pub state_of_bus: Vec<Option<usize>>,
    /// The bus of every DER (index = control input j, 0-based).
    pub der_buses: Vec<usize>,
    /// The bus of every meter (index = sensor, 0-based).
    pub meter_buses: Vec<usize>,
    /// What one state unit is, for the legend (e.g. "0.01 p.u.").
    pub state_unit: String,
    /// The bus voltages in p.u. and the band they are counted against: the
    /// tab then draws the extremes, the buses outside and the reactive
    /// energy per slot ([`super::feeder_band`]); `None`: the network only.
    pub band: Option<VoltageBand>,
    /// Where each bus is drawn (x right, y down, from 0; units as the tree
    /// layout's, a bus dot 0.28 across); `None`: [`tree_layout`].
    pub positions: Option<Vec<[f32; 2]>>,
}

impl FeederLayout {
    /// Where each bus is drawn: [`FeederLayout::positions`], or the tree
    /// layout of `parent`.
    pub fn drawn_positions(&self) -> Result<Vec<[f32; 2]>, RecordError> {
        match &self.positions {
            Some(p) => Ok(p.clone()),
            None => tree_layout(&self.parent).map_err(|r| invalid("feeder", r)),
        }
    }
}

/// One scheduler's run on the feeder (the trajectories of its example episode).
#[derive(Debug, Clone, Copy)]
pub struct FeederSeries<'a> {
    /// The scheduler's entity name (as in [`super::SchedulerTrace::name`]).
    pub name: &'a str,
    /// Sensors (0-based) reporting in slot k, k = 1..K.
    pub sequence: &'a [Vec<usize>],
    /// True state, k = 0..K.
    pub state: &'a [Vec<f64>],
    /// Kalman estimate, k = 0..K.
    pub estimate: &'a [Vec<f64>],
    /// DER set-points in DER steps after slot k, k = 1..K (empty: none
    /// known, and the tab draws no reactive energy).
    pub setpoint: &'a [Vec<f64>],
}

/// Distance between rows, in units of the bus spacing along a row: room for
/// a meter's name between two rows.
pub const ROW_SPACING: f32 = 1.7;

/// Positions `[x, y]` of a rooted tree given by its parent array: `x` is the
/// depth (hops from the root), `y` a row times `ROW_SPACING`. Every bus
/// continues on its parent's row through its heaviest child (largest subtree,
/// lowest index on ties), so the longest feeder runs as one straight trunk.
/// Every other child starts a lateral, drawn as a block of rows hung below
/// its parent's row at the first depth where it fits: rows are shared by
/// laterals whose depth ranges leave a free bus between them, and the
/// lateral's connector (down its parent's column) crosses nothing. Packing
/// instead of one new row per lateral keeps a 141-bus feeder about as wide as
/// it is deep, which a wide viewer pane can show at a readable size.
pub fn tree_layout(parent: &[Option<usize>]) -> Result<Vec<[f32; 2]>, String> {
    let n = parent.len();
    let roots: Vec<usize> = (0..n).filter(|&b| parent[b].is_none()).collect();
    if roots.len() != 1 {
        return Err(format!(
            "a feeder needs exactly one bus without a parent, found {}",
            roots.len()
        ));
    }
    let mut children = vec![Vec::new(); n];
    for (b, p) in parent.iter().enumerate() {
        if let Some(p) = *p {
            if p >= n {
                return Err(format!("bus {b}: parent {p} out of range (0..{n})"));
            }
            children[p].push(b);
        }
    }
    // Depth-first order from the root; a bus never reached is on a cycle.
    let mut order = Vec::with_capacity(n);
    let mut stack = vec![roots[0]];
    while let Some(b) = stack.pop() {
        order.push(b);
        stack.extend(children[b].iter().rev());
    }
    if order.len() != n {
        return Err(format!(
            "{} bus(es) are not connected to the substation (a cycle in the parent array)",
            n - order.len()
        ));
    }
    let mut size = vec![1usize; n];
    let mut depth = vec![0usize; n];
    for &b in &order {
        if let Some(p) = parent[b] {
            depth[b] = depth[p] + 1;
        }
    }
    for &b in order.iter().rev() {
        if let Some(p) = parent[b] {
            size[p] += size[b];
        }
    }
    for c in &mut children {
        // Heaviest first; the sort is stable, so ties keep the lower index.
        c.sort_by(|a, b| size[*b].cmp(&size[*a]));
    }
    let tree = Tree { children, depth };
    let block = tree.block(roots[0]);
    let mut pos = vec![[0.0f32; 2]; n];
    for (b, row) in block.buses {
        pos[b] = [tree.depth[b] as f32, ROW_SPACING * row as f32];
    }
    Ok(pos)
}

struct Tree {
    /// Heaviest child first.
    children: Vec<Vec<usize>>,
    depth: Vec<usize>,
}

/// A subtree drawn on rows 0.. (its heavy path on row 0): what each row
/// occupies, as closed depth intervals (buses, the horizontal foot of a
/// lateral, and single columns where a connector passes) with the bus whose
/// connector drew it, if any, and each bus's row.
struct Block {
    rows: Vec<Vec<Span>>,
    buses: Vec<(usize, usize)>,
}

/// Depths `a..=z` of a row; the parent bus whose lateral's connector or
/// foot it is (siblings share their parent's column, which is no crossing);
/// the distance it keeps: 2 (a free bus) between buses, 1 (no overlap) from
/// a connector passing through.
#[derive(Clone, Copy)]
struct Span {
    a: usize,
    z: usize,
    from: Option<usize>,
    gap: usize,
}

impl Tree {
    /// The recursion descends one level per light edge, at most log2(n).
    fn block(&self, head: usize) -> Block {
        let mut path = vec![head];
        while let Some(&h) = self.children[*path.last().expect("non-empty")].first() {
            path.push(h);
        }
        let last = *path.last().expect("non-empty");
        let mut block = Block {
            rows: vec![vec![Span {
                a: self.depth[head],
                z: self.depth[last],
                from: None,
                gap: 2,
            }]],
            buses: path.iter().map(|&b| (b, 0)).collect(),
        };
        // Laterals nearest the path's far end first: a lateral only reaches
        // right of its parent, so those placed earlier never lie on the
        // column of a connector placed later further left.
        for &b in path.iter().rev() {
            let col = self.depth[b];
            for &c in self.children[b].iter().skip(1) {
                let mut sub = self.block(c);
                // The foot of the L from the parent's column.
                sub.rows[0][0].a = col;
                sub.rows[0][0].from = Some(b);
                // Below the block's last row nothing is in the way; above it,
                // a connector can only meet its siblings' (laterals placed
                // earlier start right of this column).
                let row = (1..=block.rows.len())
                    .find(|&r| block.fits(&sub, r, b, col))
                    .expect("the row below the block's last one always fits");
                for t in 1..row {
                    block.row_mut(t).push(Span {
                        a: col,
                        z: col,
                        from: Some(b),
                        gap: 1,
                    });
                }
                for (j, spans) in sub.rows.into_iter().enumerate() {
                    block.row_mut(row + j).extend(spans);
                }
                block
                    .buses
                    .extend(sub.buses.into_iter().map(|(b, r)| (b, r + row)));
            }
        }
        block
    }
}

impl Block {
    fn row_mut(&mut self, r: usize) -> &mut Vec<Span> {
        if self.rows.len() <= r {
            self.rows.resize_with(r + 1, Vec::new);
        }
        &mut self.rows[r]
    }

    /// Whether `sub`, a lateral of bus `parent` at depth `col`, can hang at
    /// row `row`: its connector passes rows 1..row touching nothing but its
    /// siblings', and on each of its rows a free bus separates it from what
    /// is there already.
    fn fits(&self, sub: &Block, row: usize, parent: usize, col: usize) -> bool {
        let at = |r: usize| self.rows.get(r).map_or(&[][..], |v| &v[..]);
        let connector_clear = (1..row).all(|t| {
            at(t)
                .iter()
                .all(|s| col < s.a || s.z < col || s.from == Some(parent))
        });
        connector_clear
            && sub.rows.iter().enumerate().all(|(j, spans)| {
                spans.iter().all(|x| {
                    at(row + j).iter().all(|s| {
                        let gap = s.gap.min(x.gap);
                        x.z + gap <= s.a || s.z + gap <= x.a
                    })
                })
            })
    }
}

/// One line strip per branch: straight along a row, L-shaped (down the
/// parent's column, then along the child's row) into a lateral.
pub fn branch_strips(parent: &[Option<usize>], pos: &[[f32; 2]]) -> Vec<Vec<[f32; 2]>> {
    parent
        .iter()
        .enumerate()
        .filter_map(|(b, p)| {
            let (pp, pb) = (pos[(*p)?], pos[b]);
            Some(if pp[1] == pb[1] {
                vec![pp, pb]
            } else {
                vec![pp, [pp[0], pb[1]], pb]
            })
        })
        .collect()
}

/// Diverging colour for a deviation `v` on the scale `±scale`: blue below
/// nominal, near-white at 0, red above (ColorBrewer's RdBu anchors).
pub fn deviation_color(v: f64, scale: f64) -> [u8; 3] {
    const ANCHORS: [[f64; 3]; 5] = [
        [33.0, 102.0, 172.0],
        [103.0, 169.0, 207.0],
        [247.0, 247.0, 247.0],
        [239.0, 138.0, 98.0],
        [178.0, 24.0, 43.0],
    ];
    let t = if scale > 0.0 && v.is_finite() {
        (v / scale).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let x = (t + 1.0) * 2.0; // 0..4 over the anchors
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let mut c = [0u8; 3];
    for (ch, out) in c.iter_mut().enumerate() {
        *out = (ANCHORS[i][ch] * (1.0 - f) + ANCHORS[i + 1][ch] * f).round() as u8;
    }
    c
}

/// Radius of a bus dot, in grid units (buses are one unit apart).
const BUS_RADIUS: f32 = 0.28;

/// What the blueprint needs to lay out the Feeder tab.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct FeederTab {
    /// Scheduler entity names, one row of views each.
    pub(super) names: Vec<String>,
    /// Largest x (depth) and y (row) of the layout, for the views' bounds.
    pub(super) extent: [f32; 2],
    /// Whether the band's curves are drawn, and with them the reactive energy.
    pub(super) band: bool,
    pub(super) energy: bool,
}

impl FeederTab {
    /// The tab for `names` on `layout`, before anything is logged.
    pub(super) fn of(layout: &FeederLayout, names: &[String]) -> Result<FeederTab, RecordError> {
        check_layout(layout, None)?;
        let pos = layout.drawn_positions()?;
        Ok(FeederTab {
            names: names.to_vec(),
            extent: extent(&pos),
            band: layout.band.is_some(),
            energy: layout.band.as_ref().is_some_and(|b| b.step_mvarh.is_some()),
        })
    }
}

/// Where each meter's name is drawn: just below the meter; drawn at bus
/// coordinates, where the phases of a bus sit side by side and neighbours
/// can be close, a name goes one line lower for every earlier meter within
/// two units to either side on its row, so the names do not cover each other.
fn meter_name_positions(layout: &FeederLayout, pos: &[[f32; 2]]) -> Vec<[f32; 2]> {
    let at: Vec<[f32; 2]> = layout.meter_buses.iter().map(|&b| pos[b]).collect();
    at.iter()
        .enumerate()
        .map(|(i, p)| {
            let below = if layout.positions.is_some() {
                at[..i]
                    .iter()
                    .filter(|q| (q[0] - p[0]).abs() < 2.0 && (q[1] - p[1]).abs() < 0.3)
                    .count()
            } else {
                0
            };
            [p[0], p[1] + 0.62 + 0.5 * below as f32]
        })
        .collect()
}

fn extent(pos: &[[f32; 2]]) -> [f32; 2] {
    pos.iter()
        .fold([0.0f32; 2], |m, p| [m[0].max(p[0]), m[1].max(p[1])])
}

fn check_layout(layout: &FeederLayout, n_state: Option<usize>) -> Result<(), RecordError> {
    let buses = layout.bus_names.len();
    let bad = |reason: String| Err(invalid("feeder", reason));
    if layout.parent.len() != buses || layout.state_of_bus.len() != buses {
        return bad(format!(
            "{} bus names, {} parents and {} state indices",
            buses,
            layout.parent.len(),
            layout.state_of_bus.len()
        ));
    }
    if let Some(b) = layout
        .der_buses
        .iter()
        .chain(&layout.meter_buses)
        .find(|&&b| b >= buses)
    {
        return bad(format!("DER or meter at bus index {b} of {buses}"));
    }
    if let Some(p) = &layout.positions {
        if p.len() != buses {
            return bad(format!("{} positions for {buses} buses", p.len()));
        }
        if let Some(b) = p
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return bad(format!("bus index {b} has no finite position"));
        }
    }
    if let Some(n) = n_state {
        if let Some(i) = layout.state_of_bus.iter().flatten().find(|&&i| i >= n) {
            return bad(format!("state index {i} but the state has {n} entries"));
        }
        if let Some(b) = layout.band.as_ref().filter(|b| b.v_op_pu.len() != n) {
            return bad(format!(
                "{} operating-point voltages but the state has {n} entries",
                b.v_op_pu.len()
            ));
        }
    }
    Ok(())
}

impl Recorder {
    /// Logs the Feeder tab: the network once, then per scheduler the bus
    /// colours at every step and the polled meters. Call once, after the
    /// schedulers; the layout gets its tab in [`Recorder::finish`].
    pub fn log_feeder(
        &mut self,
        layout: &FeederLayout,
        series: &[FeederSeries<'_>],
    ) -> Result<(), RecordError> {
        let n_state = series.first().and_then(|s| s.state.first()).map(Vec::len);
        check_layout(layout, n_state)?;
        let pos = layout.drawn_positions()?;
        for s in series {
            let k_plus_1 = s.sequence.len() + 1;
            if s.state.len() != k_plus_1 || s.estimate.len() != k_plus_1 {
                return Err(invalid(
                    s.name,
                    format!(
                        "feeder series: {} slots but {} states and {} estimates (need K + 1)",
                        s.sequence.len(),
                        s.state.len(),
                        s.estimate.len()
                    ),
                ));
            }
            if !s.setpoint.is_empty() && s.setpoint.len() != s.sequence.len() {
                return Err(invalid(
                    s.name,
                    format!(
                        "feeder series: {} slots but {} set-points (need K or none)",
                        s.sequence.len(),
                        s.setpoint.len()
                    ),
                ));
            }
            if let Some(i) = s
                .sequence
                .iter()
                .flatten()
                .find(|&&i| i >= layout.meter_buses.len())
            {
                return Err(invalid(
                    s.name,
                    format!("feeder series: sensor {i} has no meter bus"),
                ));
            }
        }
        self.begin()?;
        let rec = self.rec();
        let err = |e: rerun::RecordingStreamError| self.err(e);
        rec.log_static(
            "feeder/network",
            &rerun::LineStrips2D::new(branch_strips(&layout.parent, &pos))
                .with_colors([rerun::Color::from_rgb(110, 110, 110)])
                .with_radii([rerun::Radius::new_scene_units(0.04)]),
        )
        .map_err(err)?;
        if let Some(root) = layout.parent.iter().position(Option::is_none) {
            rec.log_static(
                "feeder/substation",
                &rerun::Points2D::new([pos[root]])
                    .with_radii([BUS_RADIUS * 1.6])
                    .with_colors([rerun::Color::from_rgb(200, 200, 200)])
                    .with_labels([format!("substation {}", layout.bus_names[root])]),
            )
            .map_err(err)?;
        }
        if !layout.der_buses.is_empty() {
            // Smaller than the bus spacing, so neighbouring squares never merge;
            // the labels show on hover only (they would cover the meters').
            let side = 0.8;
            rec.log_static(
                "feeder/ders",
                &rerun::Boxes2D::from_centers_and_sizes(
                    layout.der_buses.iter().map(|&b| pos[b]),
                    layout.der_buses.iter().map(|_| [side, side]),
                )
                .with_colors([rerun::Color::from_rgb(80, 200, 120)])
                .with_labels(
                    layout
                        .der_buses
                        .iter()
                        .enumerate()
                        .map(|(j, &b)| format!("DER {} at bus {}", j + 1, layout.bus_names[b])),
                )
                .with_show_labels(false),
            )
            .map_err(err)?;
        }
        if !layout.meter_buses.is_empty() {
            rec.log_static(
                "feeder/meters",
                &rerun::Points2D::new(layout.meter_buses.iter().map(|&b| pos[b]))
                    .with_radii([BUS_RADIUS * 1.5])
                    .with_colors([rerun::Color::from_rgb(20, 20, 20)])
                    .with_draw_order(10.0),
            )
            .map_err(err)?;
            // The names sit just below their meters: a label at the meter's
            // own position would be hidden under the bus dot.
            rec.log_static(
                "feeder/meters/names",
                &rerun::Points2D::new(meter_name_positions(layout, &pos))
                    .with_radii([0.01])
                    .with_colors([rerun::Color::from_rgb(190, 190, 190)])
                    .with_labels((0..layout.meter_buses.len()).map(|i| self.sensor_label(i)))
                    .with_draw_order(30.0),
            )
            .map_err(err)?;
        }

        // One colour scale for every view, so colours compare across schedulers.
        let scale = series
            .iter()
            .flat_map(|s| s.state.iter().chain(s.estimate.iter()))
            .flatten()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let bus_pos: Vec<[f32; 2]> = pos.clone();
        for s in series {
            for (what, values) in [("true", s.state), ("estimate", s.estimate)] {
                let path = format!("feeder/{}/{what}", s.name);
                rec.log_static(
                    path.as_str(),
                    &rerun::Points2D::new(bus_pos.iter().copied())
                        .with_radii([BUS_RADIUS])
                        .with_draw_order(20.0),
                )
                .map_err(err)?;
                let colors: Vec<rerun::Color> = values
                    .iter()
                    .flat_map(|x| {
                        layout.state_of_bus.iter().map(move |i| {
                            let v = i.map_or(0.0, |i| x[i]);
                            let [r, g, b] = deviation_color(v, scale);
                            rerun::Color::from_rgb(r, g, b)
                        })
                    })
                    .collect();
                let cols = rerun::Points2D::update_fields()
                    .with_colors(colors)
                    .columns(std::iter::repeat_n(pos.len(), values.len()))
                    .map_err(|e| self.err(e))?;
                rec.send_columns(
                    path.as_str(),
                    [rerun::TimeColumn::new_sequence(
                        TIMELINE,
                        (0..values.len() as i64).collect::<Vec<_>>(),
                    )],
                    cols,
                )
                .map_err(err)?;
            }
            let polled_pos: Vec<[f32; 2]> = s
                .sequence
                .iter()
                .flatten()
                .map(|&i| pos[layout.meter_buses[i]])
                .collect();
            let labels: Vec<String> = s
                .sequence
                .iter()
                .flatten()
                .map(|&i| format!("{} reports", self.sensor_label(i)))
                .collect();
            let lengths: Vec<usize> = s.sequence.iter().map(Vec::len).collect();
            let path = format!("feeder/{}/polled", s.name);
            rec.log_static(
                path.as_str(),
                &rerun::Points2D::update_fields()
                    .with_radii([BUS_RADIUS * 2.2])
                    .with_colors([rerun::Color::from_rgb(255, 200, 0)])
                    .with_draw_order(5.0),
            )
            .map_err(err)?;
            let cols = rerun::Points2D::update_fields()
                .with_positions(polled_pos)
                .with_labels(labels)
                .columns(lengths)
                .map_err(|e| self.err(e))?;
            rec.send_columns(
                path.as_str(),
                [rerun::TimeColumn::new_sequence(
                    TIMELINE,
                    (1..=s.sequence.len() as i64).collect::<Vec<_>>(),
                )],
                cols,
            )
            .map_err(err)?;
        }
        let drawing = if layout.positions.is_some() {
            "Each dot is a node (bus.phase), drawn where the feeder's script places its bus \
             (`BusCoords`), the phases of a bus side by side (1, 2, 3 from the left); a line \
             joins each node to the same phase of the bus it hangs from."
        } else {
            "Each dot is a bus, drawn as a one-line diagram: the longest feeder runs left to \
             right from the substation, laterals branch downwards."
        };
        let mut legend = format!(
            "# Feeder\n\n{drawing}\n\n\
             * colour: voltage deviation at the time cursor — **blue** below nominal, \
             **white** nominal, **red** above; full colour at ±{scale:.3} state units \
             (1 unit = {unit}), the largest deviation of the recording\n\
             * left view: true voltages of the first Monte Carlo run; right view: the \
             Kalman estimate\n\
             * dark ring: a meter (labelled with its sensor); **yellow ring**: the meter \
             reporting in slot k\n\
             * green square: a DER\n",
            unit = if layout.state_unit.is_empty() {
                "the scenario's state unit"
            } else {
                &layout.state_unit
            }
        );
        if let Some(b) = &layout.band {
            legend.push_str(&format!(
                "\n## Below the network, per slot (same run)\n\n\
                 * the lowest and the highest bus voltage (p.u.) against the band \
                 {lo}–{hi} p.u. (ANSI C84.1 Range A, grey)\n\
                 * how many buses lie outside the band\n\
                 * the reactive energy the DERs used so far, Σ |Q|·Δt in MVArh (over a \
                 day only)\n\n\
                 The comparison's table and JSON count the same over all runs.\n",
                lo = b.range_pu.0,
                hi = b.range_pu.1
            ));
        }
        self.text_static("feeder/legend", &legend, true)?;
        let energy = match &layout.band {
            Some(b) => self.log_feeder_band(b, series)?,
            None => false,
        };
        self.feeder = Some(FeederTab {
            names: series.iter().map(|s| s.name.to_owned()).collect(),
            extent: extent(&pos),
            band: layout.band.is_some(),
            energy,
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The IEEE 33-bus feeder's topology (Baran & Wu): trunk 1–18, laterals
    /// 2–19…22, 3–23…25, 6–26…33; buses 0-based here.
    fn ieee33_parent() -> Vec<Option<usize>> {
        // (first bus of a run, its parent): each run continues bus by bus.
        let runs = [(1, 0, 18), (18, 1, 22), (22, 2, 25), (25, 5, 33)];
        let mut p = vec![None; 33];
        for (start, parent, end) in runs {
            p[start] = Some(parent);
            for (b, slot) in p.iter_mut().enumerate().take(end).skip(start + 1) {
                *slot = Some(b - 1);
            }
        }
        p
    }

    /// Whether two axis-parallel segments cross or overlap anywhere except at
    /// a shared end point.
    fn touch(a: ([f32; 2], [f32; 2]), b: ([f32; 2], [f32; 2])) -> bool {
        let lo = |u: f32, v: f32| u.min(v);
        let hi = |u: f32, v: f32| u.max(v);
        let (ax0, ax1, ay0, ay1) = (
            lo(a.0[0], a.1[0]),
            hi(a.0[0], a.1[0]),
            lo(a.0[1], a.1[1]),
            hi(a.0[1], a.1[1]),
        );
        let (bx0, bx1, by0, by1) = (
            lo(b.0[0], b.1[0]),
            hi(b.0[0], b.1[0]),
            lo(b.0[1], b.1[1]),
            hi(b.0[1], b.1[1]),
        );
        let overlap = ax0 <= bx1 && bx0 <= ax1 && ay0 <= by1 && by0 <= ay1;
        let shared = [a.0, a.1].iter().any(|p| *p == b.0 || *p == b.1);
        overlap && !shared
    }

    #[test]
    fn ieee33_layout_is_a_straight_trunk_with_laterals_below() {
        let parent = ieee33_parent();
        let pos = tree_layout(&parent).unwrap();
        // The trunk (buses 1..18, the heaviest path) is row 0, at depths 0..17.
        for (b, p) in pos.iter().enumerate().take(18) {
            assert_eq!(*p, [b as f32, 0.0], "bus {}", b + 1);
        }
        // Every other bus is below the trunk, one hop right of its parent.
        for b in 18..33 {
            let p = parent[b].unwrap();
            assert_eq!(pos[b][0], pos[p][0] + 1.0, "bus {}", b + 1);
            let row = pos[b][1] / ROW_SPACING;
            assert!(
                (row - row.round()).abs() < 1e-5,
                "bus {} is on a row",
                b + 1
            );
            assert!(pos[b][1] > 0.0, "bus {}", b + 1);
        }
        // No two buses share a position.
        for a in 0..33 {
            for b in a + 1..33 {
                assert_ne!(pos[a], pos[b], "buses {} and {}", a + 1, b + 1);
            }
        }
    }

    #[test]
    fn branches_never_cross_on_random_trees() {
        // Random recursive trees (each bus hangs off an earlier one), from a
        // fixed linear congruential sequence so the test is reproducible.
        let mut state = 12345u64;
        let mut next = |m: usize| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as usize) % m
        };
        for trial in 0..40 {
            let n = 2 + trial * 3;
            let parent: Vec<Option<usize>> = (0..n).map(|b| (b > 0).then(|| next(b))).collect();
            let pos = tree_layout(&parent).unwrap();
            let strips = branch_strips(&parent, &pos);
            type Segment = ([f32; 2], [f32; 2]);
            let segs: Vec<(usize, Segment)> = strips
                .iter()
                .enumerate()
                .flat_map(|(e, s)| s.windows(2).map(move |w| (e, (w[0], w[1]))))
                .collect();
            for (i, &(ea, sa)) in segs.iter().enumerate() {
                for &(eb, sb) in &segs[i + 1..] {
                    // Strips of the same parent share its column: allowed.
                    let same_parent = parent[ea + 1] == parent[eb + 1];
                    if ea != eb && !same_parent {
                        assert!(!touch(sa, sb), "trial {trial}: {sa:?} and {sb:?} cross");
                    }
                }
            }
            for a in 0..n {
                for b in a + 1..n {
                    assert_ne!(pos[a], pos[b], "trial {trial}: buses {a} and {b}");
                }
            }
        }
    }

    #[test]
    fn short_laterals_share_a_row_and_long_ones_go_below() {
        // Trunk 0..=9; one-bus laterals 10 at bus 1 and 11 at bus 5 fit side
        // by side on row 1; the three-bus lateral 12-13-14 at bus 3 would
        // reach bus 11's column, so it hangs below, on row 2.
        let mut parent: Vec<Option<usize>> = (0..10usize).map(|b| b.checked_sub(1)).collect();
        parent.extend([Some(1), Some(5), Some(3), Some(12), Some(13)]);
        let pos = tree_layout(&parent).unwrap();
        let row = |b: usize| (pos[b][1] / ROW_SPACING).round() as usize;
        assert!((0..10).all(|b| row(b) == 0), "{pos:?}");
        assert_eq!((row(10), row(11)), (1, 1), "{pos:?}");
        assert_eq!([row(12), row(13), row(14)], [2, 2, 2], "{pos:?}");
    }

    #[test]
    fn bad_trees_are_refused() {
        assert!(tree_layout(&[None, None])
            .unwrap_err()
            .contains("exactly one"));
        assert!(tree_layout(&[None, Some(5)])
            .unwrap_err()
            .contains("out of range"));
        let e = tree_layout(&[None, Some(2), Some(1)]).unwrap_err();
        assert!(e.contains("not connected"), "{e}");
    }

    #[test]
    fn colours_run_from_blue_through_white_to_red() {
        assert_eq!(deviation_color(-1.0, 1.0), [33, 102, 172]);
        assert_eq!(deviation_color(0.0, 1.0), [247, 247, 247]);
        assert_eq!(deviation_color(1.0, 1.0), [178, 24, 43]);
        assert_eq!(deviation_color(5.0, 1.0), [178, 24, 43], "clamped");
        assert_eq!(deviation_color(f64::NAN, 1.0), [247, 247, 247]);
        let mid = deviation_color(-0.25, 1.0);
        assert!(mid[2] > mid[0], "below nominal leans blue: {mid:?}");
    }
}
