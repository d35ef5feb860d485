apiVersion: apps/v1
kind: Deployment
metadata:
  name: crusher-cycle-bridge
spec:
  # One bridge per stream; Recreate, so that two pods never hold the same MQTT client id.
  replicas: 1
  revisionHistoryLimit: 5
  strategy:
    type: Recreate
  selector:
    matchLabels: {}
  template:
    metadata:
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      # SIGTERM: the bridge publishes `offline` on P/status, disconnects and exits 0 within seconds.
      terminationGracePeriodSeconds: 15
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: bridge
          image: crusher-cycle
          imagePullPolicy: IfNotPresent
          args: ["bridge", "--config", "/etc/crusher/stream.json", "--metrics-addr", "0.0.0.0:9100"]
          env:
            - name: CRUSHER_MQTT
              value: mqtt://mosquitto:1883
            - name: CRUSHER_TOPIC_PREFIX
              value: crusher-cycle
            - name: CRUSHER_LOG_FORMAT
              value: json
            - name: CRUSHER_MQTT_USERNAME
              valueFrom:
                secretKeyRef:
                  name: crusher-bridge-mqtt
                  key: username
                  optional: true
            - name: CRUSHER_MQTT_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: crusher-bridge-mqtt
                  key: password
                  optional: true
          ports:
            - name: metrics
              containerPort: 9100
              protocol: TCP
          volumeMounts:
            - name: stream
              mountPath: /etc/crusher
              readOnly: true
          resources:
            # A 10 000-chunk flood peaks at 16 MiB resident (tests/cli/bridge.rs); the queue holds
            # at most --max-queued-bytes (64 MiB) of chunks.
            requests:
              cpu: 100m
              memory: 64Mi
            limits:
              cpu: "1"
              memory: 256Mi
          livenessProbe:
            httpGet:
              path: /metrics
              port: metrics
            initialDelaySeconds: 2
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            runAsUser: 65532
            runAsGroup: 65532
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: stream
          configMap:
            name: crusher-bridge-stream
