// The few DOM helpers every module uses. Data from the daemon (names,
// reasons, anything a user typed) goes into the page as text, never as HTML.

export const $ = id => document.getElementById(id);

/// An element with attributes and children; strings become text nodes.
export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k.startsWith('on')) e[k] = v;
    else if (v !== undefined && v !== null) e.setAttribute(k, v);
  }
  for (const c of children.flat()) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

export function button(label, onclick) {
  return el('button', { onclick }, label);
}

/// A table row of cells; each cell is text, a node, or `{ text, class, title }`.
export function row(cells) {
  return el('tr', {}, cells.map(c => {
    if (c instanceof Node || typeof c !== 'object' || c === null) return el('td', {}, c ?? '');
    return el('td', { class: c.class, title: c.title }, c.text ?? '', ...(c.children || []));
  }));
}

/// Fills a <select> with `{ name, label }` choices, keeping the selection if it is still offered.
export function options(select, choices) {
  const keep = select.value;
  select.replaceChildren(...choices.map(c => new Option(c.label, c.name)));
  if (choices.some(c => c.name === keep)) select.value = keep;
}

export const fmt = (v, d = 1) => (Number.isFinite(v) ? v.toFixed(d) : '–');
/// Three significant digits, without exponents for the usual range.
export const sig = v => (!Number.isFinite(v) ? '–' : Math.abs(v) >= 1000 ? v.toFixed(0) : Number(v.toPrecision(3)).toString());
