# Envoy in front of the planner-pg replicas (compose profile "scaled").
# gRPC is HTTP/2: each call is balanced on its own (least request), not each connection,
# which a plain L4 balancer would pin to one replica. Replicas are found by Docker's DNS
# (one A record per replica) and taken out by the gRPC health check.
static_resources:
  listeners:
    - name: grpc
      address:
        socket_address: {address: 0.0.0.0, port_value: 8080}
      filter_chains:
        - filters:
            - name: envoy.filters.network.http_connection_manager
              typed_config:
                "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                stat_prefix: grpc
                codec_type: AUTO
                stream_idle_timeout: 0s  # PlanCell streams may be quiet while a stage runs
                route_config:
                  virtual_hosts:
                    - name: planner
                      domains: ["*"]
                      routes:
                        - match: {prefix: "/"}
                          route:
                            cluster: planner
                            timeout: 0s  # no route timeout: the client's grpc-timeout rules
                            max_stream_duration:
                              grpc_timeout_header_max: 0s
                http_filters:
                  - name: envoy.filters.http.router
                    typed_config:
                      "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router
  clusters:
    - name: planner
      type: STRICT_DNS
      dns_refresh_rate: 5s
      lb_policy: LEAST_REQUEST
      typed_extension_protocol_options:
        envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
          "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
          explicit_http_config:
            http2_protocol_options:
              max_concurrent_streams: 100
      load_assignment:
        cluster_name: planner
        endpoints:
          - lb_endpoints:
              - endpoint:
                  address:
                    socket_address: {address: planner-pg, port_value: 50051}
      health_checks:
        - timeout: 3s
          interval: 5s
          unhealthy_threshold: 2
          healthy_threshold: 1
          grpc_health_check:
            service_name: cellseq.v1.PlannerService
admin:
  address:
    socket_address: {address: 0.0.0.0, port_value: 9901}
