// Mounts the studio-base App with the shipped layout as its only layout, in memory: no sign-in,
// no extension catalogue, no telemetry. The layout id in the URL (?layoutId=rotorhil) selects
// it, and ?ds=foxglove-websocket&ds.url=... opens the connection.
/* global App, AppSetting, FoxgloveWebSocketDataSourceFactory, initI18n, waitForFonts */
(async () => {
  const settings = new Map([
    [AppSetting.COLOR_SCHEME, "dark"],
    [AppSetting.TIMEZONE, "UTC"],
    [AppSetting.TELEMETRY_ENABLED, false],
    [AppSetting.CRASH_REPORTING_ENABLED, false],
    [AppSetting.UPDATES_ENABLED, false],
    [AppSetting.HIDE_SIGN_IN_PROMPT, true],
    [AppSetting.LAUNCH_PREFERENCE, "web"],
    [AppSetting.SHOW_OPEN_DIALOG_ON_STARTUP, false],
    [AppSetting.MESSAGE_RATE, 60],
  ]);
  const listeners = new Map();
  const appConfiguration = {
    get: (key) => settings.get(key),
    set: async (key, value) => {
      settings.set(key, value);
      for (const cb of listeners.get(key) ?? []) cb(value);
    },
    addChangeListener: (key, cb) => listeners.set(key, [...(listeners.get(key) ?? []), cb]),
    removeChangeListener: (key, cb) =>
      listeners.set(key, (listeners.get(key) ?? []).filter((c) => c !== cb)),
  };

  const layoutData = await (await fetch("/layout.json")).json();
  const now = new Date().toISOString();
  const layouts = new Map(); // namespace -> Map(id -> layout)
  const ns = (n) => layouts.get(n) ?? layouts.set(n, new Map()).get(n);
  const layoutStorage = {
    list: async (n) => [...ns(n).values()],
    get: async (n, id) => ns(n).get(id),
    put: async (n, layout) => (ns(n).set(layout.id, layout), layout),
    delete: async (n, id) => void ns(n).delete(id),
    importLayouts: async () => {},
    migrateUnnamespacedLayouts: async () => {},
  };
  ns("local").set("rotorhil", {
    id: "rotorhil",
    name: "rotorhil live",
    permission: "CREATOR_WRITE",
    baseline: { data: layoutData, savedAt: now },
    working: undefined,
    syncInfo: undefined,
  });

  // The workspace's sidebars (persisted by the app in localStorage): closed, so the screenshot
  // is the layout alone.
  if (!new URLSearchParams(window.location.search).has("sidebar")) localStorage.setItem(
    "fox.workspace",
    JSON.stringify({ state: { sidebarItem: null, leftSidebarOpen: false }, version: 0 }),
  );

  await waitForFonts();
  await initI18n();
  ReactDOM.render(
    React.createElement(App, {
      deepLinks: [window.location.href],
      appConfiguration,
      dataSources: [new FoxgloveWebSocketDataSourceFactory()],
      layoutStorage,
      extensionLoaders: [],
      enableGlobalCss: true,
    }),
    document.getElementById("root"),
  );
})().catch((e) => console.error("host:", e));
