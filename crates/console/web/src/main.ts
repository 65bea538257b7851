// Entry point: the gRPC-Web transport on this page's origin, then the console.
import { createGrpcWebTransport } from "@connectrpc/connect-web";
import { initApi } from "./api";
import { startApp } from "./app";

initApi((interceptors) => createGrpcWebTransport({ baseUrl: location.origin, interceptors }));
startApp().catch(() => undefined);
