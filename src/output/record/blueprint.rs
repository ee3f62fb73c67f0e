//! The dashboard layout sent inside every recording: a Rerun blueprint built
//! here (tabs, views, legends, axis ranges), so the viewer opens on it without
//! any extra file. The views are described in `viz/README.md`.

use super::*;

// The search curve's logging lives beside the tab that draws it; `record`
// (mod.rs) declares only this module, so it is reached from here.
#[path = "search.rs"]
mod search;

impl Recorder {
    /// The blueprint of `plan`, its view properties and the names of its tabs
    /// (in [`TAB_NAMES`]' order, before the one asked for moves first).
    pub(super) fn blueprint(&self, plan: &layout::Plan) -> (Blueprint, Props, Vec<String>) {
        let scheds = &plan.scheds;
        let n_sensors = self.sensor_names.len();
        let mut props = Props::new();
        let legend_top_right = PlotLegend::new().with_corner(Corner2D::RightTop);
        let series = time_series;
        let sensor_axis = ScalarAxis::new()
            .with_range(rerun::components::Range1D::new(0.5, n_sensors as f64 + 0.5));
        let allocation_contents = |n: &str| -> Vec<String> {
            if n_sensors <= SENSOR_PALETTE.len() {
                (1..=n_sensors)
                    .map(|i| format!("/{n}/allocation/S{i}"))
                    .collect()
            } else {
                vec![format!("/{n}/allocation")]
            }
        };
        let heatmap = |title: String, path: String, colormap, props: &mut Props| {
            with_props(
                TensorView::new(title).with_contents([path]),
                props,
                &[
                    (
                        "TensorViewFit",
                        &TensorViewFit::new().with_scaling(ViewFit::Fill),
                    ),
                    (
                        "TensorScalarMapping",
                        &TensorScalarMapping::new().with_colormap(colormap),
                    ),
                ],
            )
        };

        // Compare: one column per scheduler, then the relaxation and the summary.
        let mut columns: Vec<ContainerLike> = Vec::new();
        for s in scheds {
            let n = &s.name;
            let mut views: Vec<ContainerLike> = Vec::new();
            let mut shares: Vec<f32> = Vec::new();
            let feeder_scale = s.n_state > FEEDER_SCALE;
            if s.has_example && feeder_scale {
                views.push(heatmap(
                    format!("{n} · true voltage deviation: rows bus, columns slot k; cyan low → yellow high"),
                    format!("/{n}/heatmap/voltage"),
                    rerun::components::Colormap::CyanToYellow,
                    &mut props,
                ));
                shares.push(2.5);
            }
            if s.has_example {
                let title = if feeder_scale {
                    format!("{n} · the {WORST_BUSES} buses of largest deviation: true (thick), estimate (thin); the others in the legend")
                } else {
                    format!("{n} · voltages: true (thick), estimate (thin)")
                };
                views.push(series(
                    title,
                    vec![format!("/{n}/state"), format!("/{n}/estimate")],
                    &mut props,
                ));
                shares.push(3.0);
            }
            views.push(series(
                format!("{n} · trace P_k (estimation error)"),
                vec![format!("/{n}/covariance/trace")],
                &mut props,
            ));
            shares.push(2.0);
            views.push(
                StateTimelineView::new(format!("{n} · who reports in slot k"))
                    .with_contents([format!("/{n}/selection")])
                    .into(),
            );
            shares.push(1.2);
            views.push(with_props(
                TimeSeriesView::new(format!("{n} · reporting sensor per slot"))
                    .with_contents([format!("/{n}/selection/sensors")]),
                &mut props,
                &[
                    ("PlotLegend", &legend_top_right),
                    ("ScalarAxis", &sensor_axis),
                ],
            ));
            shares.push(1.8);
            // The bars' colours and x positions already say which sensor they are;
            // the legend would only repeat entity paths over the bars.
            views.push(with_props(
                BarChartView::new(format!("{n} · slots per sensor (x = sensor number)"))
                    .with_contents(allocation_contents(n)),
                &mut props,
                &[("PlotLegend", &PlotLegend::new().with_visible(false))],
            ));
            shares.push(2.0);
            columns.push(Vertical::new(views).with_row_shares(shares).into());
        }
        let mut side: Vec<ContainerLike> = Vec::new();
        let mut side_shares: Vec<f32> = Vec::new();
        if plan.relax {
            side.push(with_props(
                TensorView::new(format!(
                    "relaxed · weights π: rows S1 (top) … S{n_sensors}, columns slot k; 0 dark → 1 yellow"
                ))
                .with_contents(["/relaxed/weights"]),
                &mut props,
                &[
                    ("TensorViewFit", &TensorViewFit::new().with_scaling(ViewFit::Fill)),
                    (
                        "TensorScalarMapping",
                        &TensorScalarMapping::new().with_colormap(rerun::components::Colormap::Viridis),
                    ),
                ],
            ));
            side_shares.push(2.0);
            side.push(series(
                "relaxed · weight π_{i,k} per sensor".to_owned(),
                vec!["/relaxed/weights/sensors".to_owned()],
                &mut props,
            ));
            side_shares.push(2.0);
        }
        let mut bound_contents: Vec<String> = scheds
            .iter()
            .map(|s| format!("/{}/covariance/trace_sum", s.name))
            .collect();
        let bound_title = if plan.relax {
            bound_contents.push("/relaxed/lower_bound".to_owned());
            "Σ_{j≤k} trace P_j vs relaxed lower bound (compare at k = K)"
        } else {
            "Σ_{j≤k} trace P_j"
        };
        side.push(with_props(
            TimeSeriesView::new(bound_title).with_contents(bound_contents),
            &mut props,
            &[(
                "PlotLegend",
                &PlotLegend::new().with_corner(Corner2D::LeftTop),
            )],
        ));
        side_shares.push(2.0);
        side.push(
            TextDocumentView::new("summary")
                .with_contents(["/meta/summary"])
                .into(),
        );
        side_shares.push(1.6);
        columns.push(Vertical::new(side).with_row_shares(side_shares).into());
        let compare = Horizontal::new(columns).with_name("Compare");

        // Estimation: each state with its ±2σ band, one row per state.
        let n_state = scheds
            .iter()
            .filter(|s| s.has_example)
            .map(|s| s.n_state)
            .max()
            .unwrap_or(0);
        let est_cols: Vec<ContainerLike> = scheds
            .iter()
            .filter(|s| s.has_example)
            .map(|s| {
                let n = &s.name;
                let family = [
                    format!("/{n}/state"),
                    format!("/{n}/estimate"),
                    format!("/{n}/estimate/upper"),
                    format!("/{n}/estimate/lower"),
                ];
                if s.n_state > FEEDER_SCALE {
                    return Vertical::new([
                        series(
                            format!("{n} · the {WORST_BUSES} buses of largest deviation: true, estimate ±2σ; the others in the legend"),
                            family.to_vec(),
                            &mut props,
                        ),
                        heatmap(
                            format!("{n} · variance P_k(i,i): rows bus, columns slot k; dark low → yellow at the 95th percentile and above"),
                            format!("/{n}/heatmap/variance"),
                            rerun::components::Colormap::Viridis,
                            &mut props,
                        ),
                    ])
                    .into();
                }
                // One row per state: the families with only state i shown.
                let rows: Vec<ContainerLike> = (0..s.n_state)
                    .map(|i| {
                        let only: Vec<bool> = (0..s.n_state).map(|j| j == i).collect();
                        let mut view = TimeSeriesView::new(format!(
                            "{n} · {}: true, estimate ±2σ",
                            self.state_label(i)
                        ))
                        .with_contents(family.iter().cloned());
                        for path in &family {
                            view = view.with_override(
                                path.as_str(),
                                &rerun::SeriesLines::new().with_visible_series(only.iter().copied()),
                            );
                        }
                        with_props(view, &mut props, &[("PlotLegend", &legend_top_right)])
                    })
                    .collect();
                Vertical::new(rows).into()
            })
            .collect();

        // Monte Carlo.
        let mc_cols: Vec<ContainerLike> = scheds
            .iter()
            .filter(|s| s.has_bands)
            .map(|s| {
                let n = &s.name;
                Vertical::new([
                    series(
                        format!("{n} · Monte Carlo cumulative cost: mean, 5 % and 95 %"),
                        vec![format!("/{n}/mc/cost/**")],
                        &mut props,
                    ),
                    series(
                        format!("{n} · Monte Carlo voltages: mean, 5 % and 95 %"),
                        vec![format!("/{n}/mc/state/**")],
                        &mut props,
                    ),
                ])
                .into()
            })
            .collect();

        // Details.
        let detail_cols: Vec<ContainerLike> = scheds
            .iter()
            .map(|s| {
                let n = &s.name;
                let stride = super::scheduler::matrix_stride(s.n_state, s.horizon);
                let matrix_title = if stride == 1 {
                    format!("{n} · P_k at the time cursor")
                } else {
                    format!("{n} · P_k, logged every {stride} slots: the latest at or before the cursor")
                };
                let mut top: Vec<ContainerLike> = vec![
                    with_props(
                        TensorView::new(matrix_title)
                            .with_contents([format!("/{n}/covariance/matrix")]),
                        &mut props,
                        &[
                            (
                                "TensorViewFit",
                                &TensorViewFit::new().with_scaling(ViewFit::FillKeepAspectRatio),
                            ),
                            (
                                "TensorScalarMapping",
                                &TensorScalarMapping::new()
                                    .with_colormap(rerun::components::Colormap::Viridis),
                            ),
                        ],
                    ),
                    TextDocumentView::new(format!("{n} · allocation"))
                        .with_contents([format!("/{n}/allocation/table")])
                        .into(),
                ];
                if s.n_state > FEEDER_SCALE {
                    top.insert(
                        1,
                        heatmap(
                            format!("{n} · variance P_k(i,i): rows bus, columns slot k"),
                            format!("/{n}/heatmap/variance"),
                            rerun::components::Colormap::Viridis,
                            &mut props,
                        ),
                    );
                }
                let top = Horizontal::new(top);
                let mut v: Vec<ContainerLike> = vec![
                    top.into(),
                    series(
                        format!("{n} · variances P_k(i,i)"),
                        vec![format!("/{n}/covariance/variance")],
                        &mut props,
                    ),
                ];
                if s.has_example {
                    if s.n_control > 0 {
                        v.push(series(
                            format!("{n} · control u_k"),
                            vec![format!("/{n}/control")],
                            &mut props,
                        ));
                    }
                    v.push(series(
                        format!("{n} · cumulative cost (example episode)"),
                        vec![format!("/{n}/cost/**")],
                        &mut props,
                    ));
                }
                v.push(
                    TextLogView::new(format!("{n} · selection log"))
                        .with_contents([format!("/{n}/selection/log")])
                        .into(),
                );
                let mut shares = vec![1.0; v.len()];
                shares[0] = 1.6;
                Vertical::new(v).with_row_shares(shares).into()
            })
            .collect();

        let scenario = Horizontal::new([
            TextDocumentView::new("scenario")
                .with_contents(["/meta/scenario"])
                .into(),
            TextDocumentView::new("summary")
                .with_contents(["/meta/summary"])
                .into(),
        ])
        .with_name("Scenario");

        let mut tabs: Vec<(&str, ContainerLike)> = Vec::new();
        if let Some(lines) = &plan.sweep {
            let mut v: Vec<ContainerLike> = vec![series(
                "sweep · mean cost J (95 % CI) and exact E[J] per point".into(),
                lines.iter().map(|n| format!("/sweep/{n}/**")).collect(),
                &mut props,
            )];
            v.push(series(
                "sweep · parameter value per point".into(),
                vec!["/sweep/parameter".into()],
                &mut props,
            ));
            tabs.push((
                "Sweep",
                Vertical::new(v)
                    .with_row_shares([3.0, 1.0])
                    .with_name("Sweep")
                    .into(),
            ));
        }
        if !scheds.is_empty() || plan.sweep.is_none() {
            tabs.push(("Compare", compare.into()));
        }
        if n_state > 0 {
            tabs.push((
                "Estimation",
                Horizontal::new(est_cols).with_name("Estimation").into(),
            ));
        }
        if !mc_cols.is_empty() {
            tabs.push((
                "Monte Carlo",
                Horizontal::new(mc_cols).with_name("Monte Carlo").into(),
            ));
        }
        if !detail_cols.is_empty() {
            tabs.push((
                "Details",
                Horizontal::new(detail_cols).with_name("Details").into(),
            ));
        }
        // The branch and bound's incumbent and bound against time (logged
        // by `log_search` for every `optimal…` scheduler of a recording).
        let searches: Vec<ContainerLike> = scheds
            .iter()
            .filter(|s| s.name.starts_with("optimal"))
            .map(|s| {
                let n = &s.name;
                Vertical::new([
                    series(
                        format!("{n} · incumbent and proven lower bound against search time (s)"),
                        vec![
                            format!("/{n}/search/incumbent"),
                            format!("/{n}/search/bound"),
                        ],
                        &mut props,
                    ),
                    TextDocumentView::new(format!("{n} · certificate"))
                        .with_contents([format!("/{n}/search/summary")])
                        .into(),
                ])
                .with_row_shares([4.0, 1.0])
                .into()
            })
            .collect();
        if !searches.is_empty() {
            tabs.push((
                "Search",
                Horizontal::new(searches).with_name("Search").into(),
            ));
        }
        if let Some(f) = &plan.feeder {
            tabs.push(("Feeder", feeder_tab(f, &mut props)));
        }
        tabs.push(("Scenario", scenario.into()));
        let names: Vec<String> = tabs.iter().map(|(n, _)| n.to_string()).collect();
        // The viewer opens on the first tab (the SDK names the active tab by
        // an id it does not expose), so the tab asked for moves first.
        if let Some(i) = self
            .open_tab
            .as_deref()
            .and_then(|want| names.iter().position(|n| same_tab(n, want)))
        {
            let t = tabs.remove(i);
            tabs.insert(0, t);
        }

        let bp = Blueprint::new(Tabs::new(tabs.into_iter().map(|(_, t)| t)))
            .with_auto_layout(false)
            .with_auto_views(false)
            .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
            .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
            .with_time_panel(
                TimePanel::new()
                    .with_timeline(if plan.sweep.is_some() {
                        SWEEP_TIMELINE
                    } else {
                        TIMELINE
                    })
                    .with_play_state(PlayState::Following)
                    .with_state(PanelState::Collapsed),
            );
        (bp, props, names)
    }

    /// Sends the layout. The SDK's `Blueprint` cannot carry view properties (legend
    /// corner, axis range, tensor fit), so its messages are captured in memory,
    /// the properties are added to the same blueprint store, and everything is
    /// forwarded to the recording with the activation last.
    pub(super) fn send_blueprint(&self, plan: &layout::Plan) -> Result<(), RecordError> {
        let (bp, props, names) = self.blueprint(plan);
        if let Some(want) = self.open_tab.as_deref() {
            if !names.iter().any(|n| same_tab(n, want)) {
                return Err(RecordError::NoSuchTab {
                    want: want.to_owned(),
                    tabs: names,
                });
            }
        }
        let (scratch, storage) = RecordingStreamBuilder::new(APP_ID)
            .enabled(true)
            .send_properties(false)
            .memory()
            .map_err(|e| self.err(e))?;
        bp.send(
            &scratch,
            BlueprintActivation {
                make_active: true,
                make_default: true,
            },
        )
        .map_err(|e| self.err(e))?;
        let mut activation = None;
        let mut msgs = Vec::new();
        for m in storage.take() {
            match m {
                LogMsg::BlueprintActivationCommand(_) => activation = Some(m),
                _ if m.store_id().is_blueprint() => msgs.push(m),
                _ => {}
            }
        }
        drop(scratch);
        let Some(bp_id) = msgs.first().map(|m| m.store_id().clone()) else {
            return Err(self.err("the SDK produced an empty blueprint"));
        };

        let (prop_rec, prop_storage) = RecordingStreamBuilder::new(bp_id.application_id().clone())
            .recording_id(bp_id.recording_id().clone())
            .enabled(true)
            .send_properties(false)
            .blueprint()
            .memory()
            .map_err(|e| self.err(e))?;
        prop_rec.set_time_sequence("blueprint", 0);
        for (path, batches) in props {
            prop_rec
                .log_serialized_batches(path, false, batches)
                .map_err(|e| self.err(e))?;
        }
        msgs.extend(
            prop_storage
                .take()
                .into_iter()
                .filter(|m| matches!(m, LogMsg::ArrowMsg(id, _) if *id == bp_id)),
        );
        drop(prop_rec);

        for m in msgs {
            self.rec().record_msg(m);
        }
        if let Some(a) = activation {
            self.rec().record_msg(a);
        }
        Ok(())
    }
}

/// The Feeder tab: per scheduler, the network coloured by the true voltages
/// and, beside it, by the estimate; the legend on the right.
fn feeder_tab(f: &super::feeder::FeederTab, props: &mut Props) -> ContainerLike {
    use rerun::external::re_sdk_types::datatypes::{Range1D, Range2D};
    // The whole network with a margin for the labels (y grows downwards).
    let bounds =
        rerun::external::re_sdk_types::blueprint::archetypes::VisualBounds2D::new(Range2D {
            x_range: Range1D([-1.5, f64::from(f.extent[0]) + 1.5]),
            y_range: Range1D([-1.2, f64::from(f.extent[1]) + 1.2]),
        });
    let common = [
        "/feeder/network",
        "/feeder/substation",
        "/feeder/ders",
        "/feeder/meters/**",
    ];
    let mut view = |n: &str, what: &str, title: String| -> ContainerLike {
        let mut contents: Vec<String> = common.iter().map(|s| s.to_string()).collect();
        contents.push(format!("/feeder/{n}/{what}"));
        contents.push(format!("/feeder/{n}/polled"));
        with_props(
            Spatial2DView::new(title).with_contents(contents),
            props,
            &[("VisualBounds2D", &bounds)],
        )
    };
    let rows: Vec<ContainerLike> = f
        .names
        .iter()
        .map(|n| {
            Horizontal::new([
                view(
                    n,
                    "true",
                    format!("{n} · true voltages (run 1), polled meter ringed"),
                ),
                view(n, "estimate", format!("{n} · Kalman estimate")),
            ])
            .into()
        })
        .collect();
    let network: ContainerLike = if f.band {
        // One view per count with every scheduler overlaid: the day's
        // differences between schedules read off one axis.
        let per = |what: &str| -> Vec<String> {
            f.names
                .iter()
                .map(|n| format!("/feeder/{n}/{what}"))
                .collect()
        };
        let mut extremes = per("extremes");
        extremes.push("/feeder/range_a".into());
        let mut counts = vec![
            time_series(
                "lowest and highest bus voltage (p.u.) against Range A, run 1".into(),
                extremes,
                props,
            ),
            time_series("buses outside Range A, run 1".into(), per("outside"), props),
        ];
        if f.energy {
            counts.push(time_series(
                "reactive energy used so far (MVArh), run 1".into(),
                per("reactive"),
                props,
            ));
        }
        let n_rows = rows.len() as f32;
        Vertical::new([Vertical::new(rows).into(), Horizontal::new(counts).into()])
            .with_row_shares([n_rows, 0.9])
            .into()
    } else {
        Vertical::new(rows).into()
    };
    Horizontal::new([
        network,
        TextDocumentView::new("feeder · legend")
            .with_contents(["/feeder/legend"])
            .into(),
    ])
    .with_column_shares([5.0, 1.0])
    .with_name("Feeder")
    .into()
}

/// Every tab a recording can have, in the order shown (each recording has
/// those its data asks for).
pub const TAB_NAMES: [&str; 8] = [
    "Sweep",
    "Compare",
    "Estimation",
    "Monte Carlo",
    "Details",
    "Search",
    "Feeder",
    "Scenario",
];

/// Whether `want` names tab `name`: case, spaces, hyphens and underscores
/// do not count (`monte-carlo` is "Monte Carlo").
pub fn same_tab(name: &str, want: &str) -> bool {
    let key = |s: &str| -> String {
        s.chars()
            .filter(|c| !matches!(c, ' ' | '-' | '_'))
            .flat_map(char::to_lowercase)
            .collect()
    };
    key(name) == key(want)
}

/// A time-series view of `contents` with its legend top right (where it
/// covers the least: the first slots are the interesting ones).
fn time_series(title: String, contents: Vec<String>, props: &mut Props) -> ContainerLike {
    let legend_top_right = PlotLegend::new().with_corner(Corner2D::RightTop);
    with_props(
        TimeSeriesView::new(title).with_contents(contents),
        props,
        &[("PlotLegend", &legend_top_right)],
    )
}

/// View properties to add to the blueprint: (blueprint entity path, components).
type Props = Vec<(String, Vec<rerun::SerializedComponentBatch>)>;

fn with_props(
    view: impl Into<ContainerLike>,
    props: &mut Props,
    archetypes: &[(&str, &dyn rerun::AsComponents)],
) -> ContainerLike {
    let c = view.into();
    if let ContainerLike::View(v) = &c {
        for (name, arch) in archetypes {
            props.push((
                format!("{}/{name}", v.blueprint_path()),
                arch.as_serialized_batches(),
            ));
        }
    }
    c
}
