// Hash routes (#/view/arg?query): mounts one view at a time and aborts the previous one's work.
export interface Route {
  view: string;
  arg: string;
  query: URLSearchParams;
}

/** A view renders into `root`; everything it starts stops when `signal` aborts. */
export type View = (root: HTMLElement, route: Route, signal: AbortSignal) => void;

export function parseHash(hash: string): Route {
  const raw = hash.replace(/^#/, "");
  const [path, q = ""] = raw.split("?", 2);
  const parts = path.split("/").filter(Boolean);
  const view = parts[0] ?? "";
  const arg = parts.slice(1).map(decodeURIComponent).join("/");
  return { view, arg, query: new URLSearchParams(q) };
}

export function currentRoute(): Route {
  return parseHash(location.hash);
}

/** Starts routing: `onRoute` runs before each view (for the nav), `fallback` for unknown hashes. */
export function startRouter(
  views: Record<string, View>,
  root: HTMLElement,
  fallback: string,
  onRoute: (r: Route) => void,
): () => void {
  let ctrl: AbortController | null = null;
  const render = () => {
    const route = currentRoute();
    const view = views[route.view];
    if (!view) {
      location.replace(`#/${fallback}`);
      return;
    }
    ctrl?.abort();
    ctrl = new AbortController();
    root.replaceChildren();
    onRoute(route);
    view(root, route, ctrl.signal);
  };
  window.addEventListener("hashchange", render);
  render();
  return render;
}
