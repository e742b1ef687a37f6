// The dashboard layout (dashboards/mwr.foxglove-layout.json) checked as
// Lichtblick reads it: each panel's config may hold only the keys that
// panel's config type has in Lichtblick (packages/suite-base/src/panels/*
// of lichtblick-suite/lichtblick, listed here in our own words), every
// message path a plot or state panel draws must reach a field of a channel
// the daemon advertises (the definitions tests/lichtblick_rules.cjs built
// from the live schemas), and the 3D panel's topics must be channels. The
// one key outside Lichtblick's types is the Foxglove app's panel title,
// `foxglovePanelTitle` (Lichtblick reads `lichtblickPanelTitle` since its
// PR #518, and ignores the other); the layout carries both so each app
// shows the same titles.
//
// `check(layout, definitions)` returns the problems as lines; the self-test
// at the bottom proves it rejects a key Lichtblick does not read.
'use strict';
const rules = require('./lichtblick_rules.cjs');

const TITLE_KEYS = ['lichtblickPanelTitle', 'foxglovePanelTitle'];
const TIMESTAMP_METHODS = ['receiveTime', 'headerStamp'];

// Keys of each panel's config, and of the objects inside it.
const PANELS = {
  Plot: {
    keys: ['paths', 'minXValue', 'maxXValue', 'minYValue', 'maxYValue', 'showLegend', 'legendDisplay',
      'showPlotValuesInLegend', 'showXAxisLabels', 'showYAxisLabels', 'isSynced', 'xAxisVal', 'xAxisPath',
      'xAxisLabel', 'yAxisLabel', 'followingViewWidth', 'sidebarDimension'],
    pathKeys: ['value', 'enabled', 'color', 'label', 'timestampMethod', 'showLine', 'lineSize'],
    numeric: true,
  },
  StateTransitions: {
    keys: ['isSynced', 'paths', 'xAxisMaxValue', 'xAxisMinValue', 'xAxisRange', 'xAxisLabel', 'showPoints'],
    pathKeys: ['color', 'value', 'label', 'enabled', 'timestampMethod'],
    numeric: false,
  },
  RawMessages: {
    keys: ['diffEnabled', 'diffMethod', 'diffTopicPath', 'expansion', 'showFullMessageForDiff', 'topicPath', 'fontSize'],
  },
  '3D': {
    keys: ['cameraState', 'followTf', 'followMode', 'scene', 'publish', 'transforms', 'topics', 'layers', 'imageMode'],
  },
};
const CAMERA = ['distance', 'perspective', 'phi', 'target', 'targetOffset', 'targetOrientation', 'thetaOffset', 'fovy', 'near', 'far'];
const SCENE = ['enableStats', 'backgroundColor', 'labelScaleFactor', 'ignoreColladaUpAxis', 'meshUpAxis', 'mainLightMode',
  'directionalLightIntensity', 'hemisphereLightIntensity', 'transforms', 'syncCamera', 'topicsVisible'];
const SCENE_TRANSFORMS = ['editable', 'showLabel', 'labelSize', 'axisScale', 'lineWidth', 'lineColor', 'enablePreloading', 'maxPreloadMessages'];
const PUBLISH = ['type', 'poseTopic', 'pointTopic', 'poseEstimateTopic', 'poseEstimateXDeviation', 'poseEstimateYDeviation', 'poseEstimateThetaDeviation'];
// Topic settings: the base settings and those of the layers mwr's channels
// use (poses; scene entities).
const TOPIC = ['visible', 'frameLocked', 'type', 'axisScale', 'arrowScale', 'color', 'showCovariance', 'covarianceColor',
  'showOutlines', 'selectedIdVariable'];
const FRAME = ['visible', 'frameLocked', 'xyzOffset', 'rpyOffset'];
const GRID = ['visible', 'frameLocked', 'instanceId', 'layerId', 'label', 'order', 'frameId', 'size', 'divisions',
  'lineWidth', 'color', 'position', 'rotation'];
const LAYOUT = ['configById', 'globalVariables', 'userNodes', 'playbackConfig', 'layout'];

function unknownKeys(obj, allowed, where, out) {
  if (obj === null || typeof obj !== 'object' || Array.isArray(obj)) {
    out.push(`${where}: expected an object`);
    return;
  }
  for (const k of Object.keys(obj)) if (!allowed.includes(k)) out.push(`${where}.${k}: a key Lichtblick does not read`);
}

function checkPaths(kind, id, cfg, definitions, out) {
  if (!Array.isArray(cfg.paths) || cfg.paths.length === 0) {
    out.push(`${id}.paths: no paths`);
    return;
  }
  cfg.paths.forEach((p, i) => {
    const where = `${id}.paths[${i}]`;
    unknownKeys(p, PANELS[kind].pathKeys, where, out);
    if (!TIMESTAMP_METHODS.includes(p.timestampMethod)) out.push(`${where}.timestampMethod: ${JSON.stringify(p.timestampMethod)}`);
    if (kind === 'Plot' && typeof p.enabled !== 'boolean') out.push(`${where}.enabled: Plot needs a boolean`);
    try {
      const def = rules.resolvePath(definitions, p.value);
      if (PANELS[kind].numeric && def.kind !== 'number') out.push(`${where}: ${p.value} is a ${def.kind}, a plot needs a number`);
      if (def.kind === 'object' || def.kind === 'array') out.push(`${where}: ${p.value} is a ${def.kind}, not a value`);
    } catch (e) {
      out.push(`${where}: ${e.message}`);
    }
  });
}

function check3d(id, cfg, definitions, out) {
  unknownKeys(cfg.cameraState, CAMERA, `${id}.cameraState`, out);
  unknownKeys(cfg.scene, SCENE, `${id}.scene`, out);
  if (cfg.scene && cfg.scene.transforms) unknownKeys(cfg.scene.transforms, SCENE_TRANSFORMS, `${id}.scene.transforms`, out);
  unknownKeys(cfg.publish, PUBLISH, `${id}.publish`, out);
  for (const [frame, s] of Object.entries(cfg.transforms || {})) unknownKeys(s, FRAME, `${id}.transforms["${frame}"]`, out);
  for (const [layer, s] of Object.entries(cfg.layers || {})) {
    unknownKeys(s, GRID, `${id}.layers["${layer}"]`, out);
    if (s.layerId !== 'foxglove.Grid') out.push(`${id}.layers["${layer}"].layerId: ${s.layerId} (only grids are checked)`);
  }
  for (const [topic, s] of Object.entries(cfg.topics || {})) {
    unknownKeys(s, TOPIC, `${id}.topics["${topic}"]`, out);
    if (!definitions.advertised.has(topic)) out.push(`${id}.topics["${topic}"]: no such channel`);
  }
}

/// The problems Lichtblick would have with `layout`, given the channels'
/// definitions by topic (JSON channels) and `advertised`, every topic.
function check(layout, definitions, advertised) {
  const out = [];
  const defs = Object.assign(Object.create({ advertised }), definitions);
  unknownKeys(layout, LAYOUT, 'layout', out);
  for (const k of ['configById', 'globalVariables', 'userNodes']) {
    if (layout[k] === null || typeof layout[k] !== 'object') out.push(`layout.${k}: Lichtblick's import needs an object`);
  }
  if (!layout.playbackConfig || typeof layout.playbackConfig.speed !== 'number') out.push('layout.playbackConfig.speed: Lichtblick\'s import needs a number');
  const placed = JSON.stringify(layout.layout);
  for (const [id, cfg] of Object.entries(layout.configById || {})) {
    const kind = id.split('!')[0];
    const panel = PANELS[kind];
    if (!panel) {
      out.push(`${id}: a panel kind this check does not know`);
      continue;
    }
    if (!placed.includes(`"${id}"`)) out.push(`${id}: configured but not placed in the layout`);
    unknownKeys(cfg, panel.keys.concat(TITLE_KEYS), id, out);
    const titles = TITLE_KEYS.map(k => cfg[k]);
    if (titles[0] !== titles[1]) out.push(`${id}: the two apps' titles differ (${titles.join(' / ')})`);
    if (panel.pathKeys) checkPaths(kind, id, cfg, defs, out);
    if (kind === 'RawMessages') {
      try {
        rules.resolvePath(defs, cfg.topicPath);
      } catch (e) {
        out.push(`${id}.topicPath: ${e.message}`);
      }
    }
    if (kind === '3D') check3d(id, cfg, defs, out);
  }
  return out;
}

/// Checks the layout file and that the check itself can fail: the same
/// layout with a key Lichtblick does not read must be rejected. Returns the
/// lines to print; throws with the problems.
function checkFile(file, definitions, advertised) {
  const layout = JSON.parse(require('fs').readFileSync(file, 'utf8'));
  const problems = check(layout, definitions, advertised);
  if (problems.length) throw new Error(`${file}:\n  ${problems.join('\n  ')}`);
  const tampered = JSON.parse(JSON.stringify(layout));
  const plot = Object.keys(tampered.configById).find(id => id.startsWith('Plot!'));
  tampered.configById[plot].title = 'a title under the key Lichtblick does not read';
  const caught = check(tampered, definitions, advertised);
  if (!caught.some(p => p.includes(`${plot}.title: a key Lichtblick does not read`))) {
    throw new Error(`the layout check let an unknown key through (${caught.join('; ') || 'no problems found'})`);
  }
  const panels = Object.keys(layout.configById).length;
  const paths = Object.values(layout.configById).reduce((n, c) => n + (c.paths ? c.paths.length : 0) + (c.topicPath ? 1 : 0), 0);
  return [`${file}: ${panels} panels, ${paths} message paths resolved against the advertised schemas`,
    `the same layout with a stray "title" key is rejected: ${caught[0]}`];
}

module.exports = { check, checkFile };
