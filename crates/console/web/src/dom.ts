// DOM helpers: terse builders for HTML and SVG elements.
export type Kid = Node | string | number | null | undefined | false | Kid[];
export type Attrs = Record<string, unknown>;

function apply(el: Element, attrs: Attrs | null | undefined): void {
  if (!attrs) return;
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith("on") && typeof v === "function") {
      el.addEventListener(k.slice(2), v as EventListener);
    } else if (k === "testid") {
      el.setAttribute("data-testid", String(v));
    } else if (k === "class" && Array.isArray(v)) {
      el.setAttribute("class", v.filter(Boolean).join(" "));
    } else {
      el.setAttribute(k, v === true ? "" : String(v));
    }
  }
}

function append(el: Node, kids: Kid[]): void {
  for (const k of kids) {
    if (k === null || k === undefined || k === false) continue;
    if (Array.isArray(k)) append(el, k);
    else el.appendChild(typeof k === "object" ? k : document.createTextNode(String(k)));
  }
}

/** An HTML element with attributes (`testid` is data-testid, `onclick` a listener) and children. */
export function h<K extends keyof HTMLElementTagNameMap>(
  tag: K,
  attrs?: Attrs | null,
  ...kids: Kid[]
): HTMLElementTagNameMap[K] {
  const el = document.createElement(tag);
  apply(el, attrs);
  append(el, kids);
  return el;
}

const SVGNS = "http://www.w3.org/2000/svg";

/** An SVG element with attributes and children. */
export function s(tag: string, attrs?: Attrs | null, ...kids: Kid[]): SVGElement {
  const el = document.createElementNS(SVGNS, tag) as SVGElement;
  apply(el, attrs);
  append(el, kids);
  return el;
}

/** Replaces every child of `el`. */
export function fill(el: Element, ...kids: Kid[]): void {
  el.replaceChildren();
  append(el, kids);
}

/** Sets an element's text (an error element's text; empty hides it through CSS). */
export function setText(el: Element, text: string): void {
  if (el.textContent !== text) el.textContent = text;
}

/** A labelled form row: label, control, and an optional field error element. */
export function field(label: string, control: HTMLElement, errorName?: string, hint?: string): HTMLElement {
  return h(
    "div",
    { class: "field" },
    h("label", null, h("span", { class: "label" }, label), control),
    hint ? h("span", { class: "hint" }, hint) : null,
    errorName ? h("span", { class: "field-error", testid: `error-${errorName}`, role: "alert" }) : null,
  );
}

/** A select with (value, text) options. */
export function select(attrs: Attrs, options: [string, string][], value = ""): HTMLSelectElement {
  const el = h("select", attrs, ...options.map(([v, t]) => h("option", { value: v }, t)));
  el.value = value;
  return el;
}

/** Resolves after `ms`, or at once when `signal` aborts (never rejects). */
export function sleep(ms: number, signal: AbortSignal): Promise<void> {
  return new Promise((resolve) => {
    if (signal.aborted) return resolve();
    const t = setTimeout(done, ms);
    function done() {
      clearTimeout(t);
      signal.removeEventListener("abort", done);
      resolve();
    }
    signal.addEventListener("abort", done);
  });
}

/** Calls `fn` at most once per animation frame. */
export function perFrame(fn: () => void): () => void {
  let queued = false;
  return () => {
    if (queued) return;
    queued = true;
    requestAnimationFrame(() => {
      queued = false;
      fn();
    });
  };
}

/** Wraps `fn` so that it runs at most once per `ms` (the last call always runs). */
export function throttled(fn: () => void, ms: number): () => void {
  let timer: ReturnType<typeof setTimeout> | null = null;
  let last = 0;
  return () => {
    if (timer) return;
    const wait = Math.max(0, last + ms - Date.now());
    timer = setTimeout(() => {
      timer = null;
      last = Date.now();
      requestAnimationFrame(fn);
    }, wait);
  };
}
